version: 1
name: pushes-and-changes
description: >
  The four kinds of event on task4-gates-3laps: a push from behind at 3 s, another from the
  front as the robot passes g2 on lap 2, an obstacle that appears far from the path at 10 s,
  gate g3 moving 5 cm after lap 1 and a 2 s motion-capture dropout at 6 s (reacting to the last
  three is the replanning issue's; here they are applied and recorded).
events:
  - at: {time_s: 3.0}
    push: {impulse_ns: 0.15, height_m: 0.12, direction_rad: 0.0}
  - at: {gate: g2, lap: 2}
    push: {impulse_ns: 0.1, height_m: 0.1, direction_rad: 3.14159}
  - at: {time_s: 10.0}
    obstacle: {circle: {center: [1.3, 1.3], radius: 0.05}}
  - at: {gate: g1, lap: 2}
    gate_moves: {gate: g3, offset: [0.0, 0.05]}
  - at: {time_s: 6.0}
    mocap_dropout: {duration_s: 2.0}
