version: 1
name: obstacle-ahead
description: >
  Issue 25's obstacle put down at speed: once two gates are passed, a 5 cm box appears on the
  path the robot is driving, 1 m ahead of it. The robot brakes short of it and replans: a
  detour, or a stop when none exists.
events:
  - at: {passed: 2}
    obstacle_ahead: {distance_m: 1.0, radius: 0.05}
