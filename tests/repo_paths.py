"""Where the tests find the repository's files, wherever a test module sits below tests/."""

from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parent
REPO = TESTS_DIR.parent
FAKE_RCPY = TESTS_DIR / "fake_rcpy"
"""A faithful stand-in for the robot's ``rcpy`` library (see its package docstring)."""
MOVINGAI = REPO / "benchmarks" / "data" / "movingai"
"""The MovingAI maps and scenario files the project carries (benchmarks/data/README.md)."""
