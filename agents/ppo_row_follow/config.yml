CropNav-RowFollow-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 2
  seed: 0
  learning_rate: 0.0003
  n_steps: 2048
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
      pi:
      - 128
      - 128
      vf:
      - 128
      - 128
    activation_fn: tanh
    ortho_init: true
    log_std_init: -0.5
  env_kwargs:
    scenario:
      intervention:
        stuck_window: 5.0
  eval_freq: 50000
  n_eval_episodes: 5
  checkpoint_freq: 50000
