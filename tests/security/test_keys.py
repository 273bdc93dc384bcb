"""`swarm-keys`: what a deployment directory holds, and how its files are protected."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from world import keys
from world.security import Deployment, DeploymentError, access_control


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_init_writes_private_self_contained_configs(tmp_path: Path) -> None:
    root = tmp_path / "dep"
    assert keys.main(["init", str(root), "--robots", "3", "--host", "hub.lan"]) == 0
    dep = Deployment(root)
    assert dep.robot_ids == [1, 2, 3]
    assert _mode(root) == 0o700
    for path in root.iterdir():
        assert _mode(path) == 0o600, path
    robot = json.loads(dep.robot_config(2).read_text())
    assert robot["mode"] == "client" and robot["connect"]["endpoints"] == ["tls/hub.lan:7447"]
    assert robot["transport"]["auth"]["usrpwd"]["user"] == "robot-2"
    assert "root_ca_certificate_base64" in robot["transport"]["link"]["tls"]
    router = json.loads(dep.config("router").read_text())
    assert router["access_control"]["default_permission"] == "deny"
    passwords = {
        json.loads(dep.config(u).read_text())["transport"]["auth"]["usrpwd"]["password"]
        for u in ("world", "operator", "observer", "robot-1", "robot-2", "robot-3")
    }
    assert len(passwords) == 6, "every process has a password of its own"
    assert not list(root.glob("*.csr")) and not list(root.glob("*.srl"))


def test_a_robot_is_allowed_only_its_own_keys() -> None:
    acl = access_control([1, 2])
    policy = next(p for p in acl["policies"] if p["subjects"] == ["robot-1"])
    rules = [r for r in acl["rules"] if r["id"] in policy["rules"]]
    ingress_puts = {
        k
        for r in rules
        if "put" in r["messages"] and "ingress" in r["flows"]
        for k in r["key_exprs"]
    }
    assert ingress_puts == {
        "swarm/*/robot/1/ack",
        "swarm/*/robot/1/lcd",
        "swarm/*/robot/1/status",
        "swarm/*/radio/to/*/from/1",
    }
    tokens = {
        k
        for r in rules
        if "liveliness_token" in r["messages"] and "ingress" in r["flows"]
        for k in r["key_exprs"]
    }
    assert tokens == {"swarm/*/alive/1"}
    assert not any("declare_queryable" in r["messages"] for r in rules)


def test_add_robot_keeps_what_was_issued(tmp_path: Path) -> None:
    root = tmp_path / "dep"
    dep = Deployment.init(root, [1])
    before = dep.robot_config(1).read_text()
    assert keys.main(["add-robot", str(root), "9-10"]) == 0
    assert dep.robot_ids == [1, 9, 10]
    assert dep.robot_config(1).read_text() == before
    assert "robot-10" in dep.config("router").read_text()


def test_bad_input_is_refused_clearly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "dep"
    Deployment.init(root, [1])
    assert keys.main(["init", str(root)]) == 1
    assert "not empty" in capsys.readouterr().err
    assert keys.main(["init", str(tmp_path / "b"), "--listen", "tcp/0.0.0.0:7447"]) == 2
    assert "tls/" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        keys.main(["add-robot", str(root), "x"])
    with pytest.raises(DeploymentError, match="no credentials"):
        Deployment(root).robot_config(5)
    assert keys.main(["add-robot", str(tmp_path / "nothing"), "3"]) == 1
