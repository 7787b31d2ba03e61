algo: ppo
env: CropNav-RowFollow-v0
seed: 0
env_kwargs:
  observation: grid
  history: 2
  centring_weight: 0.5
  scenario:
    intervention:
      stuck_window: 5.0
gym_packages:
- cropnav_gym
