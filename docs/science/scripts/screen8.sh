# Round 7 screen (seeds 0-9): one factor at a time on `stable`, for the feed-forward aim.
set -e
cd "$(dirname "$0")"
python r7.py base 0-9
python r7.py eta1 0-9 critic.lspe_eta=1.0
python r7.py eta075 0-9 critic.lspe_eta=0.75
python r7.py avg1500 0-9 actor.average_from=1500
python r7.py avg1200 0-9 actor.average_from=1200
python r7.py cap60 0-9 critic.replay_capacity=60
python r7.py noise07 0-9 noise_std=0.7
python r7.py noise14 0-9 noise_std=1.4
python r7.py gamma095 0-9 gamma=0.95
python r7.py L20 0-9 critic.inner_iterations=20
python r7.py eta1_avg1500 0-9 critic.lspe_eta=1.0 actor.average_from=1500
