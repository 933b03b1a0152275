"""Timed trajectories: smooth a route, time it under the drive limits, send it (docs/interface.md,
"Timed trajectories")."""
