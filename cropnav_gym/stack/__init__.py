"""The CropNav reference stack (paper §II): estimation, perception, supervision and control.

Every module takes arrays and never imports the environment or Gymnasium.
"""
