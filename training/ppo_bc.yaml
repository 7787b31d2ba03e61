# PPO after imitation with a decaying pull towards the imitated policy (issue 25's remedy for a
# PPO phase that lowers the imitation's validation return): training/ppo.yaml's row follower,
# but after each update one pass over the rollout's observations takes gradient steps of
# learning_rate * 100 * 0.98 ** (k - 1) (update k; 0.01 at first, halved every 34 updates, i.e.
# about 140 000 env steps) on the squared distance between the policy's mean action and the
# imitated policy's. The weights are a starting point, not tuned. Train it with
#     cropnav train ppo_bc --env-id CropNav-RowFollow-v0 --seed 0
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
  bc_coef: 100.0
  bc_decay: 0.98
  imitation:
    expert: no_recovery
    episodes: 100
    action_noise: 0.15
    rounds: [0.5, 1.0, 1.0]
    round_episodes: 40
