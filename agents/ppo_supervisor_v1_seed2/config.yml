CropNav-Supervisor-v1:
  n_timesteps: 1500000
  policy: MlpPolicy
  n_envs: 2
  seed: 2
  env_kwargs: {}
  eval_freq: 20000
  n_eval_episodes: 3
  checkpoint_freq: 10000
  imitation: null
  plateau:
    min_timesteps: 500000
    window: 5
    tolerance: 0.05
  algo: ppo
  learning_rate: 0.0003
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
    ortho_init: true
    log_std_init: 0.0
  critic_warmup: 0
  bc_coef: 0.0
  bc_decay: 1.0
