version: 1
name: shove-sideways
description: >
  Issue 25's sideways shove mid-lap: 3.03 N s to the robot's left 0.8 s after the second gate
  (between gates, where a 0.3 m skid has room: right after a gate the skid itself runs into
  its post), the impulse that skids it 0.3 m (the floor holds 0.2 N s of it during the push;
  the rest slides the 1.3 kg robot at 2.2 m/s, slowed at 0.6 g). No wheel turns: only motion
  capture sees it (run with --mocap); with odometry alone the robot steers by a pose 0.3 m off.
events:
  - at: {passed: 2, after_s: 0.8}
    push: {impulse_ns: 3.03, height_m: 0.12, direction_rad: 1.5708}
