version: 1
name: worn-robot
description: >
  Every robot deviation a world can hold, each within the spread of ROB550 robots: a heavier
  body with its battery mounted higher, unequal motors, a stiff gearbox, mismatched wheels,
  a slippery floor, a biased and tilted IMU and one period of sensor latency.
robot:
  body_mass_scale: 1.1
  com_height_scale: 1.1
  pitch_inertia_scale: 1.1
  roll_inertia_scale: 1.0
  yaw_inertia_scale: 1.05
  left_motor: {resistance_scale: 1.1, torque_constant_scale: 0.95}
  right_motor: {resistance_scale: 0.95, torque_constant_scale: 1.0}
  gearbox_friction_scale: 1.5
  wheel_diameter_mismatch: 0.01
  turn_slip: 0.02
  slip_noise: 0.001
  gyro_bias_pitch: 0.002
  gyro_bias_yaw: -0.002
  imu_mount_offset: 0.05
  sensor_latency_s: 0.01
battery:
  initial_voltage: 11.4
  internal_resistance: 0.2
