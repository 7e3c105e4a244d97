"""Companion processes (`python -m companion.cli` without --plan) for the distribution tests."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
from pathlib import Path

from tests.support.comms import ep
from tests.support.keys import node_key_args

ROOT = Path(__file__).resolve().parents[3]


class Companion:
    """One companion process waiting for its plan on the bus (no vehicle behind its link)."""

    def __init__(self, sysid: int, proc: asyncio.subprocess.Process, log: Path,
                 log_dir: Path) -> None:
        self.sysid = sysid
        self.proc = proc
        self.log = log
        self.log_dir = log_dir

    @classmethod
    async def start(
        cls, sysid: int, tmp: Path, *, listen: int, udp: int, connect: list[int],
        extra: list[str] | None = None, tag: str = "",
    ) -> Companion:
        log_dir = tmp / f"drone{sysid}"
        log_dir.mkdir(parents=True, exist_ok=True)
        log = tmp / f"companion{sysid}{tag}.log"
        argv = [
            sys.executable, "-m", "companion.cli", "--sysid", str(sysid),
            "--link", f"udpin:127.0.0.1:{udp}", "--log-dir", str(log_dir),
            "--listen", ep(listen), *[a for p in connect for a in ("--connect", ep(p))],
            "--plan-wait", "30", "--log-level", "INFO", *node_key_args(tmp, sysid),
            *(extra or []),
        ]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        with log.open("wb") as out:
            proc = await asyncio.create_subprocess_exec(
                *argv, stdout=out, stderr=asyncio.subprocess.STDOUT, env=env, cwd=ROOT
            )
        return cls(sysid, proc, log, log_dir)

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    @property
    def cache(self) -> Path:
        return self.log_dir / f"plan_drone{self.sysid}.yaml"

    async def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> int:
        if self.proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)
            try:
                await asyncio.wait_for(self.proc.wait(), timeout_s)
            except TimeoutError:
                self.proc.kill()
                await self.proc.wait()
        assert self.proc.returncode is not None
        return self.proc.returncode
