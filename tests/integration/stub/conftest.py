"""Fixtures for the stub conformance tests: stub processes and raw clients, all torn down."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.integration.stub.stubproc import RawClient
from tests.support.stubs import StubProcess


@pytest.fixture
def stubs(tmp_path: Path) -> Iterator[Callable[..., StubProcess]]:
    """Start stub processes: `stubs(args, truth=True)`; each is stopped at teardown."""
    started: list[StubProcess] = []

    def start(args: list[str], truth: bool = True) -> StubProcess:
        n = len(started)
        truth_path = tmp_path / f"truth{n}.jsonl" if truth else None
        extra = ["--truth-log", str(truth_path)] if truth_path is not None else []
        stub = StubProcess([*args, *extra], tmp_path / f"stub{n}.log", truth_path)
        started.append(stub)
        return stub

    yield start
    for stub in started:
        stub.stop()


@pytest.fixture
def clients() -> Iterator[Callable[..., RawClient]]:
    made: list[RawClient] = []

    def make(port: int, **kwargs: object) -> RawClient:
        client = RawClient(port, **kwargs)  # type: ignore[arg-type]
        made.append(client)
        return client

    yield make
    for client in made:
        client.close()
