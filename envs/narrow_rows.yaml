# 22-inch rows: 0.56 m between rows leaves 10 cm on each side of the 0.35 m wide robot.
base: serpentine
field:
  row_spacing: 0.56         # [m]
