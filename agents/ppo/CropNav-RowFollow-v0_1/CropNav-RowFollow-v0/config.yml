policy: MlpPolicy
n_envs: 1
normalize: false
n_timesteps: 500000
env_kwargs:
  observation: grid
  history: 2
  centring_weight: 0.5
  scenario:
    intervention:
      stuck_window: 5.0
