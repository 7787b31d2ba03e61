# The paper's serpentine mission over rows that follow a sine centreline: the lane heading
# swings by about ±6° along each 90 m row, so a row follower must track a changing φ.
base: serpentine
field:
  curve: sine
  curve_amplitude: 1.2      # [m] peak lateral offset of the rows
  curve_wavelength: 70.0    # [m]
