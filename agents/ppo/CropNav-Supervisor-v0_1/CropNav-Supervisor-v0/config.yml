policy: MlpPolicy
n_envs: 1
normalize: false
n_timesteps: 80000
env_kwargs: {}
