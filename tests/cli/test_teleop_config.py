"""teleop --zenoh-config: the identity file's mode and credentials survive our endpoints."""

from __future__ import annotations

import json

import pytest
from repo_paths import REPO

from balancebot.cli.teleop import _file_config
from balancebot.errors import BalanceBotError

SECURE = REPO / "configs" / "zenoh-secure" / "teleop.json5"


def test_the_identity_file_keeps_its_mode_and_credentials():
    config = _file_config(str(SECURE), ["tcp/127.0.0.1:9999"], None)
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9999"]
    assert json.loads(config.get_json("transport/auth/usrpwd/user")) == "teleop"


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
