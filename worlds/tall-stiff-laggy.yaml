version: 1
name: tall-stiff-laggy
description: >
  The worlds bench robust's seed 0 lost (runs 30, 38 and 82) in one: the centre of mass 25 %
  higher, gearboxes twice as stiff as the model's, one period of sensor latency and a pack at
  10 V. None of it shows in anything the robot measures at rest; on the plan's trajectory its
  wheels sit at full duty in the bends and the turn is lost (on main a post was touched).
robot:
  com_height_scale: 1.25
  gearbox_friction_scale: 2.0
  sensor_latency_s: 0.01
battery: {initial_voltage: 10.0}
