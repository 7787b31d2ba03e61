# QR-DQN recipes keyed by env id (format: training/README.md), for the supervisor's discrete
# mode choice (0 in-row, 1 out-row, 2 recovery). Train one with
#     cropnav train qrdqn --env-id CropNav-Supervisor-v1 --seed 0
# Unset hyperparameters take sb3-contrib's defaults, but for buffer_size (capped, as SAC's) and
# max_grad_norm (DQN's 10). QR-DQN rather than RecurrentPPO: CropNav-Supervisor-v1's features
# carry what the hold rule and the failure detector read over time, so a memoryless policy can
# express the rules, and a replay buffer reuses every decision of the slowest env (a decision
# is 5 control steps of the whole stack). target_update_interval counts env steps. Measured side
# by side with PPO on the shared 2-core machine, one torch thread: QR-DQN makes about 0.7 of
# PPO's decisions/s (57 against 80 on CropNav-Supervisor-v0, the machine loaded).

# The features without their history: a memoryless policy cannot express the hold rule here.
CropNav-Supervisor-v0:
  algo: qrdqn
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 500_000
  seed: 0
  learning_rate: 1.0e-4
  buffer_size: 100_000
  learning_starts: 5_000
  batch_size: 64
  tau: 1.0
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 5_000
  exploration_fraction: 0.1
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.02
  max_grad_norm: 10.0
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    n_quantiles: 50
  env_kwargs: {}
  eval_freq: 20_000
  n_eval_episodes: 3
  checkpoint_freq: 20_000

# The features with the time since the row was last seen, the time in the mode and μ̂'s recent
# minimum: v0's recipe with the plateau rule (training/README.md) from 500 k decisions, capped
# at 1.5 M, the exploration schedule kept at v0's 50 k decisions.
CropNav-Supervisor-v1:
  algo: qrdqn
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 1_500_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 500_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 1.0e-4
  buffer_size: 100_000
  learning_starts: 5_000
  batch_size: 64
  tau: 1.0
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 5_000
  exploration_fraction: 0.0333  # of the cap: ε falls over 50 k decisions, as v0's 0.1 of 500 k
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.02
  max_grad_norm: 10.0
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    n_quantiles: 50
  env_kwargs: {}
  eval_freq: 20_000
  n_eval_episodes: 3
  checkpoint_freq: 20_000
