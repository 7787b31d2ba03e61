# SAC recipes keyed by env id (format: training/README.md), for the tasks with Box actions.
# Train one with
#     cropnav train sac --env-id CropNav-Assist-v0 --seed 0
# Unset SAC hyperparameters take stable-baselines3's defaults, but for buffer_size (capped at
# 200 000 transitions and 1 GiB: a checkpoint carries its replay buffer). With two envs and
# train_freq 2, a gradient step follows every four env steps: SAC's gradient steps, not the envs,
# bound its speed here. Measured side by side with PPO on the shared 2-core machine, one torch
# thread: SAC runs at about a third of PPO's env steps/s on the assist task and on the row
# follower (PPO's speeds: training/ppo.yaml's header).

# The stack drives; the agent adds a bounded residual to the MPC command (or triggers recovery).
# SAC's squashed Gaussian starts with its mean near zero, the residual near the stack; the first
# learning_starts steps take uniform random actions, SAC's warm-up.
CropNav-Assist-v0:
  algo: sac
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 3_000_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 1_000_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 3.0e-4
  buffer_size: 200_000
  learning_starts: 5_000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: relu
  env_kwargs: {}
  eval_freq: 50_000
  n_eval_episodes: 3
  checkpoint_freq: 50_000

# End to end on the bird's-eye grid, as training/ppo.yaml's row follower, seeded with the
# demonstrations (issue 25's remedy for an RL phase that undoes its imitation): the imitation's
# episodes (60 lanes of the stack with DART noise, one DAgger round of 30) go into the replay
# buffer before the first step, and the actor and critics start fitted to them (bc_init), so no
# random warm-up (learning_starts 0). A row follower's observation is 1732 floats: 50 000
# transitions are 0.66 GiB, about what the imitation gives; and a gradient step's first layers
# (1732 inputs, three networks) cost most of the time, hence minibatches of 64 and 128 units.
CropNav-RowFollow-v0:
  algo: sac
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 3_000_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 1_000_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 1.0e-4
  buffer_size: 50_000
  learning_starts: 0
  batch_size: 64
  tau: 0.005
  gamma: 0.99
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: relu
    log_std_init: -2.0
  env_kwargs:
    observation: grid
    history: 2
    centring_weight: 0.5
    scenario:
      intervention: {stuck_window: 5.0}
  eval_freq: 50_000
  n_eval_episodes: 5
  checkpoint_freq: 100_000
  bc_init: true
  imitation:
    expert: no_recovery
    episodes: 60
    action_noise: 0.15
    rounds: [1.0]
    round_episodes: 30
