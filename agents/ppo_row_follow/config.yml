CropNav-RowFollow-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 2
  seed: 0
  learning_rate: 0.0001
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
    log_std_init: -2.0
  env_kwargs:
    observation: grid
    history: 2
    centring_weight: 0.5
    scenario:
      intervention:
        stuck_window: 5.0
  eval_freq: 50000
  n_eval_episodes: 5
  checkpoint_freq: 50000
  imitation:
    expert: no_recovery
    episodes: 100
    action_noise: 0.15
    rounds:
    - 0.5
    - 1.0
    - 1.0
    round_episodes: 40
    epochs: 30
    round_epochs: 15
    value_epochs: 20
    learning_rate: 0.001
    batch_size: 256
