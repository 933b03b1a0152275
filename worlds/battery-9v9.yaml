version: 1
name: battery-9v9
description: >
  A 3-cell LiPo late in its run: 9.9 V at rest (3.3 V a cell), sagging under load through
  0.15 ohm of internal resistance. Issue 24: the nominal plan falls at 5 s on it.
battery:
  initial_voltage: 9.9
  internal_resistance: 0.15
  capacity_ah: 1.5
