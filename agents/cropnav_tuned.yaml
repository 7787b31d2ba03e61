# The CropNav stack with tuned MPC gains: the assist agent's second baseline.
# Written by `cropnav tune` (cropnav_gym.experiments.tuning): a coordinate search of
# the gains position, heading, yaw_rate on tuning seeds 750000–750004 of each
# learned field (train split), scored by mean episode return. Winner: heading×0.5
# (383.7; the paper's gains: 377.1). Every candidate: cropnav_tuned.json.
mpc:
  q:
  - 8.0
  - 8.0
  - 0.5
  q_terminal:
  - 16.0
  - 16.0
  - 1.0
