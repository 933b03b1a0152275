"""Timed trajectories: smooth a route, time it under the drive limits, send it (CONTRACT §6)."""
