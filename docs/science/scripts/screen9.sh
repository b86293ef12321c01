# Round 7 screen 2 (seeds 0-9): the LSPE step eta and the inner iterations L together.
set -e
cd "$(dirname "$0")"
python r7.py eta06 0-9 critic.lspe_eta=0.6
python r7.py eta075_L15 0-9 critic.lspe_eta=0.75 critic.inner_iterations=15
python r7.py eta075_L20 0-9 critic.lspe_eta=0.75 critic.inner_iterations=20
python r7.py eta06_L20 0-9 critic.lspe_eta=0.6 critic.inner_iterations=20
python r7.py L15 0-9 critic.inner_iterations=15
python r7.py L30 0-9 critic.inner_iterations=30
python r7.py eta05_rho985 0-9 critic.replay_rho=0.985
python r7.py eta075_avg1500 0-9 critic.lspe_eta=0.75 actor.average_from=1500
