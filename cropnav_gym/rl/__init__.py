"""Learned agents: RL environments around the CropNav stack, and PPO training."""
