version: 1
name: heavy-low-battery
description: >
  Issue 24's second fall: 10.0 V, body mass +30 %, both motors' resistance +25 %.
robot:
  body_mass_scale: 1.3
  left_motor: {resistance_scale: 1.25}
  right_motor: {resistance_scale: 1.25}
battery:
  initial_voltage: 10.0
