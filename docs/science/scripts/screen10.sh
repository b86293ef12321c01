# Round 7 confirmation (fresh seeds 10-19): stable and the screen's three finalists.
set -e
cd "$(dirname "$0")"
python r7.py base_s10 10-19
python r7.py eta06_s10 10-19 critic.lspe_eta=0.6
python r7.py eta075_s10 10-19 critic.lspe_eta=0.75
python r7.py L15_s10 10-19 critic.inner_iterations=15
