"""`sim_vehicle_stub` as a separate process, for tests: one argv builder, one synchronous and one
asyncio handle. The tests never import the stub's code to drive it: it is started as
`python -m sim_vehicle_stub` and spoken to over real loopback sockets only."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from swarmcore.logrecords import read_jsonl

STUB = [sys.executable, "-m", "sim_vehicle_stub"]


def stub_argv(
    *,
    link: str,
    autopilot: str = "px4",
    home: str = "42.0,12.0,0",
    sysid: int = 1,
    speedup: float = 1.0,
    extra: tuple[str, ...] | list[str] = (),
) -> list[str]:
    """The command line of one stub vehicle."""
    return [
        *STUB, "--sysid", str(sysid), "--autopilot", autopilot, "--link", link, "--home", home,
        "--speedup", f"{speedup:g}", *extra,
    ]


def _env() -> dict[str, str]:
    return dict(os.environ, MAVLINK20="1")


class StubProcess:
    """One stub process started with the command-line `args`; `stop()` ends it (idempotent)."""

    def __init__(self, args: list[str], log_path: Path, truth_path: Path | None) -> None:
        self.args = args
        self.log_path = log_path
        self.truth_path = truth_path
        self._log = log_path.open("wb")
        self.proc = subprocess.Popen([*STUB, *args], stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=_env())

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> int | None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def truth(self) -> list[dict[str, Any]]:
        assert self.truth_path is not None
        return read_jsonl(self.truth_path)


@contextlib.asynccontextmanager
async def stub_process(
    *,
    port: int,
    autopilot: str,
    home: str,
    sysid: int = 1,
    speedup: float = 1.0,
    extra: tuple[str, ...] = (),
    log_path: Path | None = None,
) -> AsyncIterator[asyncio.subprocess.Process]:
    """A stub sending to udpout:127.0.0.1:PORT (a companion listens with udpin there) for the
    duration of the block (stopped even if a test left it SIGSTOPped)."""
    argv = stub_argv(link=f"udpout:127.0.0.1:{port}", autopilot=autopilot, home=home,
                     sysid=sysid, speedup=speedup, extra=extra)
    stderr = log_path.open("wb") if log_path is not None else asyncio.subprocess.DEVNULL
    proc = await asyncio.create_subprocess_exec(
        *argv, stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.DEVNULL,
        stderr=stderr, env=_env(),
    )
    try:
        yield proc
    finally:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGCONT)
                proc.terminate()
            try:
                async with asyncio.timeout(5.0):
                    await proc.wait()
            except TimeoutError:
                proc.kill()
                await proc.wait()
        if log_path is not None and not isinstance(stderr, int):
            stderr.close()
