# PPO after imitation with a critic warm-up (issue 25's remedy for a PPO phase that lowers the
# imitation's validation return): training/ppo.yaml's row follower, but for its first 10 updates
# (10 x 4096 env steps) the actor stays as imitated and only the value function learns, from the
# imitated policy's own rollouts; then PPO goes on as in ppo.yaml. Train it with
#     cropnav train ppo_critic_warmup --env-id CropNav-RowFollow-v0 --seed 0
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
  critic_warmup: 10
  imitation:
    expert: no_recovery
    episodes: 100
    action_noise: 0.15
    rounds: [0.5, 1.0, 1.0]
    round_episodes: 40
