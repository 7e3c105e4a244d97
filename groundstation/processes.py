"""Child processes of the ground station's simulation: started, watched, and always stopped.

Every child gets PR_SET_PDEATHSIG (Linux): if the ground station dies, even by SIGKILL, the
kernel ends its children too. `ProcessGroup.stop_all` sends SIGTERM, waits, then SIGKILLs.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

logger = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port that was free on 127.0.0.1 a moment ago (UDP by default)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_ports(count: int, kind: int = socket.SOCK_DGRAM) -> list[int]:
    """`count` distinct free ports (held open together while chosen, so no two are equal)."""
    sockets = [socket.socket(socket.AF_INET, kind) for _ in range(count)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in sockets]
    finally:
        for s in sockets:
            s.close()


@dataclass
class Child:
    name: str
    argv: list[str]
    process: subprocess.Popen[bytes]
    log_path: Path
    log_file: IO[bytes]

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.process.poll()


class ProcessGroup:
    """The processes one simulation started (a context manager that stops them all)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: dict[str, Child] = {}

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()

    def start(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None) -> Child:
        log_path = self.log_dir / f"{name}.log"
        log_file = log_path.open("ab")
        full_env = {**os.environ, "MAVLINK20": "1", **(env or {})}
        process = subprocess.Popen(
            list(argv),
            stdout=log_file,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=full_env,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        child = Child(name, list(argv), process, log_path, log_file)
        self.children[name] = child
        logger.info("started %s (pid %d)", name, process.pid)
        return child

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        child = self.children[name]
        if child.running:
            child.process.send_signal(sig)
            with_timeout(child.process, 5.0)

    def stop_all(self, grace_s: float = 5.0) -> None:
        for child in self.children.values():
            if child.running:
                child.process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for child in self.children.values():
            remaining = max(0.1, deadline - time.monotonic())
            if not with_timeout(child.process, remaining):
                logger.warning("%s did not stop on SIGTERM: killed", child.name)
                child.process.kill()
                with_timeout(child.process, 5.0)
            child.log_file.close()


def with_timeout(process: subprocess.Popen[bytes], timeout_s: float) -> bool:
    """Wait for `process` to end; False if it is still running after `timeout_s`."""
    try:
        process.wait(timeout=timeout_s)
        return True
    except subprocess.TimeoutExpired:
        return False
