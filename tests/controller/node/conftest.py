"""The controller-process fixtures (started processes, telemetry listeners) for every test here."""

from test_control_e2e import listeners, procs  # noqa: F401
