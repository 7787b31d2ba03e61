# A poor stand: one seed in five failed to emerge and long gaps (1–3 m) every 25 m of row,
# so the LiDAR often sees one row only, or the next row through a gap (paper §III, situation 1).
base: serpentine
field:
  emergence: 0.8
  long_gap_rate: 0.04       # [1/m]
  long_gap_min: 1.0         # [m]
  long_gap_max: 3.0         # [m]
