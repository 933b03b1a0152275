"""Fixtures of the live-view tests: the module's processes and one planning service."""

from __future__ import annotations

import pytest
from live_view import Procs, new_namespace, start_service


@pytest.fixture(scope="module")
def procs(tmp_path_factory):
    p = Procs(tmp_path_factory.mktemp("viz-procs"))
    yield p
    p.close()


@pytest.fixture(scope="module")
def service(procs):
    """A planning service in a namespace of its own: (namespace, endpoint)."""
    namespace = new_namespace()
    proc, endpoint = start_service(procs, namespace)
    yield namespace, endpoint
    assert procs.stop(proc) == 0
