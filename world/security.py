"""A deployment's credentials and its access policy (docs/protocol.md, "Security").

Identity is bound to the Zenoh link, not to anything in a payload: every process
connects to the router over TLS (the router proves itself with a certificate of the
deployment's own CA) and logs in with a user name and password (Zenoh `usrpwd`).  The
router's `access_control` rules (zenoh 1.x: rules, subjects, policies) then let each
user touch only its own keys, the model of ROS 2 over rmw_zenoh.  Everything not
allowed is denied.  The router must be the only way in: the processes of a secure
deployment are Zenoh clients and listen on nothing (docs/decisions.md, "Identity is
the Zenoh link").
"""

from __future__ import annotations

import base64
import json
import os
import secrets
import subprocess
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from world.net import LEASE_MS
from world.protocol import MAX_ROBOT_ID

ROUTER, WORLD, OPERATOR, OBSERVER = "router", "world", "operator", "observer"
SERVICES = (ROUTER, WORLD, OPERATOR, OBSERVER)
ROOT = "swarm/*"
"""Policies hold for every world name on the router (`swarm/<world>/...`)."""
DEFAULT_LISTEN = "tls/127.0.0.1:7447"
SECURE_TRANSPORTS = ("tls", "quic")
"""TLS over TCP by default, QUIC (TLS 1.3 over UDP) on request; docs/decisions.md,
"Secure links: TLS over TCP, or QUIC"."""
ROUTER_SNDBUF = 4 * 1024 * 1024
"""The router's socket send buffer on TLS links.  Zenoh's TLS link closes (at lease
expiry) only once a blocked write returns, so a buffer that absorbs a cut-off robot's
traffic for longer than the lease lets its tokens go on time (capped by the kernel's
net.core.wmem_max)."""
CERT_DAYS = 825
LEASE = {
    "lease": LEASE_MS,
    "keep_alive": 4,
    "queue": {"congestion_control": {"block": {"wait_before_close": 1_000 * LEASE_MS}}},
}
"""A hung or cut-off process loses its tokens within seconds, as without security; and a
link whose writes have been blocked for as long as the lease is closed too, not after
Zenoh's default 5 s."""

ALL = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
ASK = ("query", "reply")
"""To query a key: send the query (ingress), be sent its replies (egress)."""
LOOK = ("declare_liveliness_subscriber", "liveliness_query")


class DeploymentError(Exception):
    """A deployment directory that is missing, incomplete or cannot be written."""


def robot_user(robot_id: int) -> str:
    return f"robot-{robot_id}"


def _rule(
    rule_id: str, messages: Iterable[str], keys: Iterable[str], flows: str = "both"
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": ["ingress", "egress"] if flows == "both" else [flows],
        "messages": list(messages),
        "key_exprs": [f"{ROOT}/{k}" for k in keys],
    }


def _reader(user: str, keys: list[str], tokens: list[str]) -> list[dict[str, Any]]:
    """Subscribe to `keys` and be sent their puts; watch the liveliness `tokens`.
    Nothing here lets the reader put or declare a token itself (those are ingress)."""
    return [
        _rule(f"{user}-subscribe", ["declare_subscriber"], keys),
        _rule(f"{user}-hear", ["put"], keys, "egress"),
        _rule(f"{user}-look", LOOK, tokens),
        _rule(f"{user}-see", ["liveliness_token"], tokens, "egress"),
    ]


def _rules_for(user: str, robot_id: int | None) -> list[dict[str, Any]]:
    """What `user` may do.  Ingress is what it sends the router, egress what the
    router sends it; a query needs both, its replies coming back as egress."""
    if user in (WORLD, ROUTER):
        return [_rule(user, ALL, ["**"])]
    if user == OPERATOR:
        return [
            *_reader(user, ["**"], ["**"]),
            _rule("operator-ask", ASK, ["admin/*", "observe/camera/*"]),
            _rule("operator-press", ["put"], ["robot/*/key", "robots/key", "robot/*/ctl"]),
        ]
    if user == OBSERVER:
        seen = ["clock", "observe/**", "robot/*/lcd", "robot/*/status"]
        return [
            *_reader(user, seen, ["alive/*", "world/alive"]),
            _rule("observer-ask", ASK, ["observe/camera/*"]),
        ]
    assert robot_id is not None
    n = robot_id
    inbox = [
        f"robot/{n}/tick",
        f"robot/{n}/key",
        f"robot/{n}/ctl",
        "robots/key",
        "clock",
        "radio/links",
        f"radio/to/{n}/from/*",
        "radio/to/all/from/*",
    ]
    said = [*(f"robot/{n}/{k}" for k in ("ack", "lcd", "status")), f"radio/to/*/from/{n}"]
    return [
        *_reader(user, inbox, ["world/alive", "alive/*"]),
        _rule(f"{user}-say", ["put"], said),
        # Told which subscriptions exist (their key expressions, no data): its publishers'
        # matching status depends on it (subscriber-gated publishing, a sender waiting
        # for its receivers), and a subscription such as the world's `robot/*/ack` is
        # wider than any key the robot may use, so it cannot be narrowed to those.
        _rule(f"{user}-heard-by", ["declare_subscriber"], ["**"], "egress"),
        _rule(f"{user}-ask", ASK, [f"robot/{n}/**"]),
        _rule(f"{user}-token", ["liveliness_token"], [f"alive/{n}"], "ingress"),
    ]


def access_control(robot_ids: Iterable[int]) -> dict[str, Any]:
    """The router's `access_control` section: default deny, one policy per user."""
    users: list[tuple[str, int | None]] = [(s, None) for s in SERVICES]
    users += [(robot_user(n), n) for n in sorted(set(robot_ids))]
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for user, rid in users:
        own = _rules_for(user, rid)
        rules += own
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": [r["id"] for r in own], "subjects": [user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


@dataclass(frozen=True)
class Deployment:
    """A directory of credentials: a CA, the router's certificate and key, one password
    per user, and one Zenoh config file per process (`config(user)`).

    Private keys and passwords are readable by their owner only (0600, directory 0700).
    `swarm-keys` writes it; `Launcher` makes a fresh one per run."""

    root: Path

    @property
    def manifest(self) -> Path:
        return self.root / "deployment.json"

    def config(self, user: str) -> Path:
        path = self.root / f"{user}.json5"
        if not path.is_file():
            raise DeploymentError(f"no credentials for {user!r} in {self.root}")
        return path

    def robot_config(self, robot_id: int) -> Path:
        return self.config(robot_user(robot_id))

    def _read(self) -> dict[str, Any]:
        try:
            return dict(json.loads(self.manifest.read_text()))
        except (OSError, ValueError) as exc:
            raise DeploymentError(f"{self.root} is not a deployment ({exc})") from exc

    @property
    def robot_ids(self) -> list[int]:
        """The robots whose configs are in the directory: a robot host needs only those,
        `ca.pem` and (for `--id auto`) `observer.json5`, never the issuer's files."""
        ids = []
        for path in self.root.glob("robot-*.json5"):
            number = path.name.removeprefix("robot-").removesuffix(".json5")
            if number.isdigit():
                ids.append(int(number))
        return sorted(ids)

    @property
    def connect(self) -> str:
        return str(self._read()["connect"])

    @classmethod
    def init(
        cls,
        root: Path,
        robot_ids: Iterable[int],
        *,
        hosts: Iterable[str] = (),
        listen: str = DEFAULT_LISTEN,
        connect: str | None = None,
    ) -> Deployment:
        """A new deployment in `root` (which must be empty or absent)."""
        root = Path(root)
        if root.exists() and any(root.iterdir()):
            raise DeploymentError(f"{root} is not empty; choose a new directory")
        root.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(root, 0o700)
        names = ["localhost", "127.0.0.1", *hosts]
        _issue_certificates(root, names)
        port = listen.rsplit(":", 1)[-1]
        proto = listen.split("/", 1)[0]
        dep = cls(root.resolve())
        _write(
            dep.manifest,
            {
                "listen": listen,
                "connect": connect or f"{proto}/{(list(hosts) or ['localhost'])[0]}:{port}",
                "robots": [],
                "passwords": {u: secrets.token_urlsafe(24) for u in SERVICES},
            },
        )
        dep.add_robots(robot_ids)
        return dep

    def add_robots(self, robot_ids: Iterable[int]) -> None:
        """Credentials for more robots.  The router reads its policy at start, so a
        running router must be restarted to admit them."""
        state = self._read()
        for n in robot_ids:
            if not 0 <= int(n) <= MAX_ROBOT_ID:
                raise DeploymentError(f"robot id must be in 0..{MAX_ROBOT_ID}, not {n}")
            state["passwords"].setdefault(robot_user(int(n)), secrets.token_urlsafe(24))
            state["robots"] = sorted({*state["robots"], int(n)})
        _write(self.manifest, state)
        self._write_configs(state)

    def _write_configs(self, state: dict[str, Any]) -> None:
        passwords: dict[str, str] = state["passwords"]
        dictionary = self.root / "users.txt"
        _write_text(dictionary, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
        ca = str(self.root / "ca.pem")
        ca_inline = base64.b64encode((self.root / "ca.pem").read_bytes()).decode()
        router = {
            "mode": "router",
            "listen": {"endpoints": [state["listen"]]},
            "scouting": {"multicast": {"enabled": False}},
            "transport": {
                "link": {
                    "tls": {
                        "listen_certificate": str(self.root / "router.pem"),
                        "listen_private_key": str(self.root / "router.key"),
                        "root_ca_certificate": ca,
                        "so_sndbuf": ROUTER_SNDBUF,
                    },
                    "tx": LEASE,
                },
                "auth": {
                    "usrpwd": {
                        "user": ROUTER,
                        "password": passwords[ROUTER],
                        "dictionary_file": str(dictionary),
                    }
                },
            },
            "access_control": access_control(state["robots"]),
        }
        _write(self.root / f"{ROUTER}.json5", router)
        for user, password in passwords.items():
            if user != ROUTER:
                config = _client(state["connect"], ca_inline, user, password)
                _write(self.root / f"{user}.json5", config)


def _client(connect: str, ca_base64: str, user: str, password: str) -> dict[str, Any]:
    """A self-contained config: the CA is inline, so the file alone lets a process on any
    host log in (a robot host needs nothing else)."""
    return {
        "mode": "client",
        "connect": {"endpoints": [connect]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tls": {"root_ca_certificate_base64": ca_base64},
                "tx": LEASE,
            },
            "auth": {"usrpwd": {"user": user, "password": password}},
        },
    }


def _write(path: Path, obj: dict[str, Any]) -> None:
    _write_text(path, json.dumps(obj, indent=2) + "\n")


def _write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)  # mkstemp made it 0600


def _issue_certificates(root: Path, names: list[str]) -> None:
    """A CA and the router's certificate, with every name robots may dial it by."""
    alt = ",".join(
        f"IP:{n}" if n.replace(".", "").isdigit() or ":" in n else f"DNS:{n}" for n in names
    )
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    days = ["-days", str(CERT_DAYS)]
    steps = [
        ["req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", *days, "-subj", "/CN=swarm-ca"],
        ["req", *ec, "-keyout", "router.key", "-out", "router.csr", "-subj", "/CN=swarm-router"],
        ["x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
         "-CAcreateserial", "-out", "router.pem", *days, "-extfile", "router.ext"],
    ]  # fmt: skip
    _write_text(root / "router.ext", f"subjectAltName={alt}\n")
    old = os.umask(0o077)
    try:
        for step in steps:
            try:
                subprocess.run(["openssl", *step], cwd=root, check=True, capture_output=True)
            except FileNotFoundError:
                raise DeploymentError("swarm-keys needs the openssl command") from None
            except subprocess.CalledProcessError as exc:
                raise DeploymentError(f"openssl failed: {exc.stderr.decode().strip()}") from exc
    finally:
        os.umask(old)
    for leftover in ("router.csr", "router.ext", "ca.srl"):
        (root / leftover).unlink(missing_ok=True)
