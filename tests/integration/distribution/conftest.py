from __future__ import annotations

from collections.abc import AsyncIterator

import pytest

from tests.integration.distribution.helpers import Companion


@pytest.fixture
async def companions() -> AsyncIterator[list[Companion]]:
    """Companions started by a test; every one is stopped (SIGKILL at worst) at its end."""
    started: list[Companion] = []
    yield started
    for companion in started:
        await companion.stop()
