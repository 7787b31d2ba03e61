algo: qrdqn
env: CropNav-Supervisor-v1
seed: 2
env_kwargs: null
gym_packages:
- cropnav_gym
