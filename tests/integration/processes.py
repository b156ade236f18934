"""Process helpers shared by the integration tests: wait for TCP listeners, stop a child."""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from collections.abc import Sequence


def wait_listening(ports: Sequence[int], host: str = "127.0.0.1", timeout_s: float = 30.0) -> None:
    """Block until every port accepts a TCP connection (or raise TimeoutError)."""
    deadline = time.monotonic() + timeout_s
    for port in ports:
        while True:
            try:
                with socket.create_connection((host, port), timeout=1.0):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"nothing listening on {host}:{port}") from None
                time.sleep(0.05)


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM, grace_s: float = 15.0) -> None:
    """Send `sig` to a child still running, wait `grace_s`, then kill it and reap it."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(grace_s)
