"""The log writer thread: order kept, flushed when idle and on close, a full queue drops and
counts, and a slow file never blocks `put`."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from swarmcore.logwriter import (
    SLOW_LOG_ENV,
    BinarySink,
    LogWriter,
    SlowFile,
    open_file,
    slow_opener,
)


class GatedFile:
    """A file whose writes wait for `gate`; `entered` is set when the first write starts."""

    def __init__(self, inner: BinarySink) -> None:
        self.inner = inner
        self.gate = threading.Event()
        self.entered = threading.Event()
        self.flushes = 0

    def write(self, data: bytes, /) -> int:
        self.entered.set()
        assert self.gate.wait(10.0)
        return self.inner.write(data)

    def flush(self) -> None:
        self.flushes += 1
        self.inner.flush()

    def close(self) -> None:
        self.inner.close()


def gated(holder: list[GatedFile]):  # type: ignore[no-untyped-def]
    def opener(path: Path, mode: str) -> BinarySink:
        holder.append(GatedFile(open_file(path, mode)))
        return holder[0]

    return opener


def test_chunks_are_written_in_order_and_all_there_after_close(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "log.bin"  # the folder is created
    writer = LogWriter(path, queue_size=20_000)
    chunks = [f"{i}\n".encode() for i in range(10_000)]
    assert all(writer.put(c) for c in chunks)
    writer.close()
    assert path.read_bytes() == b"".join(chunks)
    assert writer.counters.written == 10_000 and writer.counters.dropped == 0


def test_an_idle_writer_flushes_without_close(tmp_path: Path) -> None:
    path = tmp_path / "log.bin"
    writer = LogWriter(path)
    writer.put(b"one\n")
    assert writer.wait_written(5.0)
    assert path.read_bytes() == b"one\n"  # on the OS, the file still open
    writer.close()


def test_close_flushes_what_is_queued(tmp_path: Path) -> None:
    files: list[GatedFile] = []
    path = tmp_path / "log.bin"
    writer = LogWriter(path, opener=gated(files))
    for i in range(5):
        writer.put(b"%d\n" % i)
    files[0].gate.set()
    writer.close()
    assert path.read_bytes() == b"0\n1\n2\n3\n4\n"
    assert files[0].flushes >= 1
    writer.close()  # idempotent


def test_a_full_queue_drops_and_counts_without_blocking(tmp_path: Path) -> None:
    files: list[GatedFile] = []
    path = tmp_path / "log.bin"
    writer = LogWriter(path, queue_size=4, opener=gated(files))
    assert writer.put(b"first\n")
    assert files[0].entered.wait(5.0)  # the thread holds "first", blocked in write
    accepted = [writer.put(b"%d\n" % i) for i in range(7)]
    assert accepted == [True] * 4 + [False] * 3
    assert writer.counters.dropped == 3 and writer.counters.queued == 5
    files[0].gate.set()
    writer.close()
    assert path.read_bytes() == b"first\n0\n1\n2\n3\n"
    assert not writer.put(b"late\n")  # after close: dropped, counted
    assert writer.counters.dropped == 4


def test_a_slow_file_does_not_block_put(tmp_path: Path) -> None:
    files: list[SlowFile] = []

    def opener(path: Path, mode: str) -> BinarySink:
        files.append(SlowFile(open_file(path, mode), delay_s=0.2))
        return files[0]

    path = tmp_path / "log.bin"
    writer = LogWriter(path, opener=opener)
    worst_s = 0.0
    start_s = time.perf_counter()
    for i in range(100):
        t0 = time.perf_counter()
        writer.put(b"%d\n" % i)
        worst_s = max(worst_s, time.perf_counter() - t0)
    total_s = time.perf_counter() - start_s
    assert total_s < 0.1 and worst_s < 0.02  # 100 writes of 0.2 s each take 20 s
    files[0].delay_s = 0.0  # the disk recovers
    writer.close()
    assert path.read_bytes() == b"".join(b"%d\n" % i for i in range(100))


def test_slow_opener_slows_every_write(tmp_path: Path) -> None:
    sink = slow_opener(0.05)(tmp_path / "slow.bin", "wb")
    t0 = time.perf_counter()
    sink.write(b"a")
    sink.write(b"b")
    assert time.perf_counter() - t0 >= 0.1
    sink.close()
    assert (tmp_path / "slow.bin").read_bytes() == b"ab"


class FailingFile:
    def write(self, data: bytes, /) -> int:
        raise OSError(28, "No space left on device")

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_write_errors_are_counted_not_raised(tmp_path: Path) -> None:
    writer = LogWriter(tmp_path / "log.bin", opener=lambda path, mode: FailingFile())
    for _ in range(3):
        writer.put(b"x\n")
    writer.close()
    assert writer.counters.write_errors == 3 and writer.counters.written == 0


def test_what_queues_up_behind_a_slow_write_goes_in_one_write(tmp_path: Path) -> None:
    path = tmp_path / "log.bin"
    writer = LogWriter(path, opener=slow_opener(0.05))
    for i in range(500):
        writer.put(b"%d\n" % i)
    assert writer.wait_written(2.0)  # 500 writes of 50 ms would take 25 s
    writer.close()
    assert path.read_bytes() == b"".join(b"%d\n" % i for i in range(500))


def test_the_environment_can_slow_the_default_opener(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(SLOW_LOG_ENV, "0.2")
    sink = open_file(tmp_path / "a.bin", "wb")
    assert isinstance(sink, SlowFile) and sink.delay_s == 0.2
    sink.close()
    monkeypatch.delenv(SLOW_LOG_ENV)
    sink = open_file(tmp_path / "b.bin", "wb")
    assert not isinstance(sink, SlowFile)
    sink.close()


class FlushTimes(SlowFile):
    """A slow file that notes when it is flushed."""

    def __init__(self, inner: BinarySink, delay_s: float) -> None:
        super().__init__(inner, delay_s)
        self.flushed_at: list[float] = []

    def flush(self) -> None:
        super().flush()
        self.flushed_at.append(time.monotonic())


def test_a_busy_writer_still_flushes_every_period(tmp_path: Path) -> None:
    files: list[FlushTimes] = []

    def opener(path: Path, mode: str) -> BinarySink:
        files.append(FlushTimes(open_file(path, mode), delay_s=0.03))
        return files[0]

    writer = LogWriter(tmp_path / "log.bin", flush_period_s=0.2, opener=opener)
    start_s = time.monotonic()
    while time.monotonic() - start_s < 1.5:  # faster than the file: never idle for long
        writer.put(b"x" * 100)
        time.sleep(0.002)
    busy_end_s = time.monotonic()
    flushes = [t for t in files[0].flushed_at if t <= busy_end_s]
    gaps = [b - a for a, b in zip([start_s, *flushes], flushes, strict=False)]
    writer.close()
    assert len(flushes) >= 3 and max(gaps) < 1.0  # every 0.2 s and a write or so, on a loaded
    # machine well under the one second promised
