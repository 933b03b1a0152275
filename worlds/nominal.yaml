version: 1
name: nominal
description: >
  The nominal robot (the simulator's task robot: 0.5 % wheel-diameter mismatch, 1 % turn slip)
  with an ideal 11.1 V supply: what every figure before world files was measured on.
