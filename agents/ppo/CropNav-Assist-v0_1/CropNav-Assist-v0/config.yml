policy: MlpPolicy
n_envs: 1
normalize: false
n_timesteps: 300000
env_kwargs: {}
