policy: MlpPolicy
n_envs: 1
normalize: false
n_timesteps: 1500000
env_kwargs: {}
