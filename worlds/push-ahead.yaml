version: 1
name: push-ahead
description: >
  Issue 25's push along the heading mid-lap: 0.375 N s from behind at 0.12 m above the axle
  once two gates are passed, the largest the driving robot survives there on task4 (a bisection
  with scripts/replan_table.py's in-process drive: 0.375 survived, 0.39 fell). The encoders and
  the IMU see it, so odometry alone knows where the robot went.
events:
  - at: {passed: 2}
    push: {impulse_ns: 0.375, height_m: 0.12, direction_rad: 0.0}
