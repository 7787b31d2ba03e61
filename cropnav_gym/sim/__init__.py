"""The simulator: the field of plants, the robot, its mission and the physics world."""
