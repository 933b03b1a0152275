version: 1
name: gate-moved
description: >
  Issue 25's moved gate: once one gate is passed, the next one (the gate the robot now drives
  toward) moves 0.2 m, diagonally in the arena's frame (0.14 m in x and in y). It must be
  passed where it is now, and counted.
events:
  - at: {passed: 1}
    gate_moves: {gate: next, offset: [0.14, 0.14]}
