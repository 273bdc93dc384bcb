"""Zenoh session settings from the shared command-line flags (world/net.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from world import net

ROBOT_CONFIG = Path(__file__).parent.parent.parent / "deploy" / "zenoh-robot.json5"


def options(*argv: str) -> net.NetOptions:
    p = argparse.ArgumentParser()
    net.add_arguments(p)
    return net.options_from_args(p.parse_args(list(argv)))


def mode_of(opts: net.NetOptions) -> str:
    return str(json.loads(net.make_config(opts).get_json("mode")))


def test_without_flags_a_process_is_a_listening_peer() -> None:
    opts = options()
    assert mode_of(opts) == "peer"
    assert json.loads(net.make_config(opts).get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


def test_a_config_file_keeps_its_mode_unless_the_flag_names_one() -> None:
    """The multi-host robot file makes a robot a client of the router; `--mode` without a
    value would otherwise have overridden it with peer."""
    assert mode_of(options("--zenoh-config", str(ROBOT_CONFIG))) == "client"
    assert mode_of(options("--zenoh-config", str(ROBOT_CONFIG), "--mode", "peer")) == "peer"
    assert mode_of(options("--mode", "client")) == "client"
