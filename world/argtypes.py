"""Argument types shared by the command lines: a wrong value is a clear argparse error."""

from __future__ import annotations

import argparse
import math


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def positive(text: str) -> float:
    """A positive finite number."""
    value = _number(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
    return value


def non_negative(text: str) -> float:
    """Zero or more; `inf` is allowed (an unlimited radio range)."""
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a non-negative number")
    return value


def fraction(text: str) -> float:
    """A probability, 0 to 1."""
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be between 0 and 1")
    return value


def arena_size(text: str) -> tuple[float, float]:
    """WxH in metres, each side between 0.3 and 100."""
    try:
        w, h = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"arena size must look like 2.0x2.0, not {text!r}"
        ) from None
    if not (0.3 <= w <= 100 and 0.3 <= h <= 100):
        raise argparse.ArgumentTypeError("arena sides must be between 0.3 and 100 m")
    return w, h


ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")


def endpoint(text: str) -> str:
    """A Zenoh locator such as tcp/0.0.0.0:7447: a known protocol, a host and a port."""
    proto, sep, address = text.partition("/")
    if not sep or proto not in ENDPOINT_PROTOCOLS or not address:
        raise argparse.ArgumentTypeError(
            f"endpoint must look like tcp/HOST:PORT ({', '.join(ENDPOINT_PROTOCOLS)}), not {text!r}"
        )
    if proto == "unixsock-stream":
        return text
    host, colon, port = address.split("#", 1)[0].rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"endpoint {text!r} needs HOST:PORT with a port 0..65535")
    return text
