# Late season: a closed canopy. GNSS multipath is at its worst and the LiDAR sees more leaves.
base: serpentine
field:
  canopy_closure: 1.0
sensors:
  gnss:
    bias_std: 0.7             # [m] stationary multipath bias at full exposure
  lidar:
    leaf_return_prob: 0.1     # [-] per-beam leaf hits at full closure
