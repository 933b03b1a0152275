version: 1
name: push-ahead
description: >
  Issue 25's push along the heading mid-lap: 0.3 N s from behind at 0.12 m above the axle once
  two gates are passed, at about 1.3 m/s. The largest a driving robot takes and still finishes
  on task4 through the chain: at 0.375 N s it does not fall but runs at 1.55 m/s, beyond the
  wheels' speed, and the balancer cannot brake it (out of the arena through the chain; 0.42
  falls). The encoders and the IMU see the push, so odometry alone knows where it went.
events:
  - at: {passed: 2}
    push: {impulse_ns: 0.3, height_m: 0.12, direction_rad: 0.0}
