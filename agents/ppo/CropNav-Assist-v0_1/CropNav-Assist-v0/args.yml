algo: ppo
env: CropNav-Assist-v0
seed: 0
env_kwargs: null
gym_packages:
- cropnav_gym
