"""teleop --zenoh-config: the identity file's mode and certificate survive our endpoints."""

from __future__ import annotations

import json

import pytest
from repo_paths import REPO

from balancebot.cli.teleop import _file_config
from balancebot.errors import BalanceBotError

SECURE = REPO / "configs" / "zenoh-secure" / "teleop.json5"


def test_the_identity_file_keeps_its_mode_and_certificate():
    config = _file_config(str(SECURE), ["tls/127.0.0.1:9999"], None)
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/endpoints")) == ["tls/127.0.0.1:9999"]
    tls = json.loads(config.get_json("transport/link/tls"))
    assert (tls["connect_certificate"], tls["enable_mtls"]) == ("certs/teleop.pem", True)


def test_without_endpoints_the_files_own_are_used():
    config = _file_config(str(SECURE), None, None)
    assert json.loads(config.get_json("connect/endpoints")) != []


def test_a_missing_or_invalid_file_names_the_option(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    for path in (tmp_path / "missing.json5", bad):
        with pytest.raises(BalanceBotError) as caught:
            _file_config(str(path), None, None)
        assert caught.value.field == "--zenoh-config"
