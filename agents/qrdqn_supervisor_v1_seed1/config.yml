CropNav-Supervisor-v1:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  seed: 1
  env_kwargs: {}
  eval_freq: 20000
  n_eval_episodes: 3
  checkpoint_freq: 20000
  imitation: null
  plateau:
    min_timesteps: 500000
    window: 5
    tolerance: 0.05
  algo: qrdqn
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  tau: 1.0
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 5000
  exploration_fraction: 0.0333
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.02
  max_grad_norm: 10.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: relu
    n_quantiles: 50
