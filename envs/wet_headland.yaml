# After rain: wet grass in the headlands and mud patches where the robot turns, so μ and ν
# change abruptly at the row ends (paper §III, situation 3).
base: serpentine
field:
  headland_terrain: wet_grass
  random_patches: 6
  random_patch_kinds: [mud, wet_grass]
  random_patch_radius: [1.0, 2.5]   # [m]
