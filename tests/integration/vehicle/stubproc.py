"""Run `sim_vehicle_stub` as a separate process for the vehicle adapter's integration tests.

The tests never import the stub: it is started as `python -m sim_vehicle_stub` and spoken to over
real loopback sockets only.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
from collections.abc import AsyncIterator
from pathlib import Path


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
    """The stub sending to udpout:127.0.0.1:PORT (the companion listens with udpin there)."""
    args = [
        sys.executable, "-m", "sim_vehicle_stub", "--sysid", str(sysid), "--autopilot", autopilot,
        "--link", f"udpout:127.0.0.1:{port}", "--home", home, "--speedup", str(speedup), *extra,
    ]
    stderr = log_path.open("wb") if log_path is not None else asyncio.subprocess.DEVNULL
    env = dict(os.environ, MAVLINK20="1")
    proc = await asyncio.create_subprocess_exec(
        *args, stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.DEVNULL,
        stderr=stderr, env=env,
    )
    try:
        yield proc
    finally:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGCONT)  # in case a test left it stopped
                proc.terminate()
            try:
                async with asyncio.timeout(5.0):
                    await proc.wait()
            except TimeoutError:
                proc.kill()
                await proc.wait()
        if log_path is not None and not isinstance(stderr, int):
            stderr.close()
