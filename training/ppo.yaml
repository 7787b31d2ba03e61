# PPO recipes keyed by env id (format: training/README.md). Train one with
#     cropnav train ppo --env-id CropNav-Supervisor-v0
# Unset PPO hyperparameters take stable-baselines3's defaults. Timestep budgets aim at under an
# hour on 2 CPU cores, evaluations included, from `python benchmarks/train_speed.py` (PPO env
# steps/s on the shared 2-core machine, one torch thread: Supervisor ≈ 50, Assist ≈ 450,
# RowFollow ≈ 1200 with one env; two envs alike); measure again when an env changes.
# An `imitation` section (training/README.md) adds the stack's episodes before PPO.

# The stack drives; the agent picks its mode (in-row, out-row, recovery) from compact features.
# Discrete actions: a little entropy bonus keeps it from locking onto one mode early. Each step
# is a decision held for 5 control steps of the whole stack: the slowest env by far.
CropNav-Supervisor-v0:
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 80_000
  seed: 0
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
  env_kwargs: {}
  eval_freq: 20_000
  n_eval_episodes: 3
  checkpoint_freq: 10_000

# The same task on what the stack sensed from the newest observation, with the time since the
# in-row verdict, mu-hat's recent minimum and trend and whether a recovery goes on (21 features;
# the cropnav-hold rule is a function of them): v0's recipe, for a like-for-like comparison.
CropNav-Supervisor-v1:
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 1_500_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 500_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
  env_kwargs: {}
  eval_freq: 20_000
  n_eval_episodes: 3
  checkpoint_freq: 10_000

# End to end: the scan's returns as a bird's-eye grid (18 x 48 cells of 0.6 m behind to 3 m
# ahead, 5 cm across; the last 2 frames) and odometry to wheel commands, in a lane. First it
# imitates the stack's LiDAR row follower (the stack without recovery drives 100 lanes with
# noise on its commands, then three DAgger rounds of 40 lanes where the policy drives more and
# more and the stack labels each step), then PPO goes on from there at a smaller step size and
# with a narrow action spread, so as not to wreck what it was taught. From scratch, 2 M PPO
# steps on 90 min-pooled sectors had reached 14 cm lateral RMS (the stack: 6 cm). A 5 s stuck
# window instead of 30 s: 25 s of a robot pressed into the stalks teach nothing. The periodic
# evaluations use the same window; `cropnav experiment learned` runs the env as registered,
# with this recipe's observation arguments.
CropNav-RowFollow-v0:
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 3_000_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 1_000_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 1.0e-4
  n_steps: 2048
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: {pi: [128, 128], vf: [128, 128]}
    activation_fn: tanh
    log_std_init: -2.0
  env_kwargs:
    observation: grid
    history: 2
    centring_weight: 0.5
    scenario:
      intervention: {stuck_window: 5.0}
  eval_freq: 50_000
  n_eval_episodes: 5
  checkpoint_freq: 50_000
  imitation:
    expert: no_recovery
    episodes: 100
    action_noise: 0.15
    rounds: [0.5, 1.0, 1.0]
    round_episodes: 40

# The stack drives; the agent adds a bounded residual to the MPC command (or triggers recovery).
# A narrow initial action spread: the residual should start near zero, i.e. near the stack.
CropNav-Assist-v0:
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 3_000_000  # the cap; the plateau rule stops it earlier
  plateau: {min_timesteps: 1_000_000, window: 5, tolerance: 0.05}
  seed: 0
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
  env_kwargs: {}
  eval_freq: 50_000
  n_eval_episodes: 3
  checkpoint_freq: 25_000

# A smoke recipe, seconds long: the raw env (Dict observations), short episodes that end at the
# first intervention. Proves the pipeline; it learns nothing worth keeping.
CropNav-v0:
  policy: MultiInputPolicy
  n_envs: 1
  n_timesteps: 2048
  seed: 0
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 64
  n_epochs: 2
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    intervention: terminate
    max_episode_steps: 300
  eval_freq: 1024
  n_eval_episodes: 2
  checkpoint_freq: 1024
