# The CropNav stack's config (cropnav_gym.stack.agent_config.AgentConfig): a sparse override of the
# code's defaults, which every key left out keeps (docs/stack.md lists them all). This file sets
# the defaults themselves, so the stack it gives is the paper's, the one driver `cropnav` runs;
# copy it and change a value to run another:
#
#   cropnav serpentine --agent agents/cropnav.yaml
#   cropnav render --agent my_stack.yaml
#   cropnav experiment table1 --agent my_stack.yaml
#
# Each parameter has one owner: the robot's facts and the control period here at the top (the
# MPC, the recovery buffer and the estimators are given them), the horizon the references are
# sampled on and the μ̂, ν̂ floors in mpc. The LiDAR entry is its beam geometry only; its noise
# belongs to the scenario (sensors.lidar).

# the robot and its clock
control_period: 0.1  # [s] the env's step
imu_period: 0.01  # [s]
wheel_speed_max: 1.2  # [m/s] the env's action scale and the MPC's v_max
track_width: 0.27  # [m] L
lidar:  # Hokuyo UST-10LX, 0.2 m ahead of the body centre
  n_beams: 1081
  fov: 4.71238898038469  # [rad] 270°
  range_min: 0.06  # [m]
  range_max: 10.0  # [m]
  mount_x: 0.2  # [m]

# Eq. (3): horizon, weights and the floors under μ̂, ν̂
mpc:
  horizon: 20  # [-] N
  dt: 0.1  # [s]
  q: [8.0, 8.0, 1.0]
  q_terminal: [16.0, 16.0, 2.0]
  r: [1.0, 0.1]
  mu_floor: 0.5
  nu_floor: 0.3
  solver: condensed  # the MPC's own SQP; "casadi": sqpmethod, then IPOPT (agents/cropnav_casadi.yaml)

# §II.E: the speeds of the references
reference:
  speed: 0.6  # [m/s]
  turn_speed: 0.25  # [m/s]

# §II.C–D and the failure detector
inrow:
  n_inrow: 50  # [points]
failure:
  mu_failure: 0.2
supervisor:
  recovery: true
  row_following: true
