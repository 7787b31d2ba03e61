CropNav-Assist-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 2
  seed: 0
  learning_rate: 0.0003
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
    ortho_init: true
    log_std_init: -1.0
  env_kwargs: {}
  eval_freq: 50000
  n_eval_episodes: 3
  checkpoint_freq: 25000
  imitation: null
