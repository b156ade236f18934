"""Picking loopback ports for `uavplan-mock` (vehicle i listens on base + 10 i)."""

from __future__ import annotations

import socket

from sitl_mock.errors import MockError


def free_base_port(span: int, host: str = "127.0.0.1", stride: int = 10, udp: bool = False) -> int:
    """A base port whose ports base, base + stride, ... below base + span were free just now.

    For tests, benchmarks and scripts that start mock vehicles on loopback (TCP, or
    with `udp` the PX4-like mock's UDP ports). There is an unavoidable race between
    this check and the mock binding the ports; callers start the mock at once.
    """
    kind = socket.SOCK_DGRAM if udp else socket.SOCK_STREAM
    for _ in range(200):
        with socket.socket(socket.AF_INET, kind) as probe:
            probe.bind((host, 0))
            base = int(probe.getsockname()[1])
        if base + span >= 65535:
            continue
        try:
            for port in range(base, base + span, stride):
                with socket.socket(socket.AF_INET, kind) as s:
                    if not udp:  # (on UDP it would let a port another socket holds pass)
                        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    s.bind((host, port))
        except OSError:
            continue
        return base
    raise MockError(f"no free block of {span} ports on {host}")
