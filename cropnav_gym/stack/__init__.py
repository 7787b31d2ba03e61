"""The CropNav reference navigation stack (paper §II): takes arrays, never imports the env."""
