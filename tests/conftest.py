"""Shared pytest fixtures and the Hypothesis profile of the property tests.

The Zenoh fixtures (router, services, client) are in zenoh_fixtures.py. The property tests run
derandomised and without Hypothesis's per-example deadline: a CI run must be reproducible, and on
a loaded machine a 200 ms deadline fails a correct example (the random search for new inputs is
``make fuzz``'s job; hangs are caught there by a hard deadline). ``HYPOTHESIS_PROFILE=explore``
brings back random inputs and the example database for a local run.
"""

import os

import pytest
from hypothesis import settings
from zenoh_fixtures import planner_client, planning_service, router_endpoint  # noqa: F401

from balancebot.cli.common import configure_logging

settings.register_profile("ci", deadline=None, derandomize=True, database=None)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True, scope="session")
def _cli_logging():
    """Logging as the command line configures it (messages on the current stderr, so capsys
    sees them), whatever test ran first: a library call logs the same in every order."""
    configure_logging()
