"""Log files written off the event loop: a bounded queue and one writer thread per file.

`LogWriter.put(chunk)` never blocks and never does I/O: it queues the bytes, or, when the queue
is full (a slow SD card, a stalled disk), drops them and counts the drop. The writer thread
writes every chunk in order, what has queued up meanwhile in one write, and flushes to the OS
whenever it has emptied the queue and at least every `flush_period_s` while it is busy, so a
killed process loses at most what was queued or written in the last second. `close()` (also
run at interpreter exit) writes what is queued, flushes and closes the file.

The flight log and the tlog of the companion and the truth log of the stub vehicle use it
(`swarmcore.logrecords` encodes the JSON-lines records). `opener` opens the file: tests give
`slow_opener(s)` to simulate a slow filesystem; the bench sets SAR_SLOW_LOG_WRITE_S for the
processes it starts (see `open_file`).
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

logger = logging.getLogger(__name__)


class BinarySink(Protocol):
    """What the writer thread needs of a file."""

    def write(self, data: bytes, /) -> int: ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


Opener = Callable[[Path, str], BinarySink]


SLOW_LOG_ENV = "SAR_SLOW_LOG_WRITE_S"


def open_file(path: Path, mode: str) -> BinarySink:
    """The default opener: the real file, binary, mode "ab" (append) or "wb" (truncate).

    With the environment variable SAR_SLOW_LOG_WRITE_S=S (benches, tests: a simulated slow
    filesystem for the logs of processes started with it) every write and flush sleeps S first.
    """
    file = path.open(mode)
    delay_s = float(os.environ.get(SLOW_LOG_ENV) or 0.0)
    return SlowFile(file, delay_s) if delay_s > 0.0 else file


@dataclass
class WriterCounters:
    queued: int = 0  # chunks accepted by put()
    written: int = 0  # chunks the thread has written
    dropped: int = 0  # chunks refused: queue full, or put() after close()
    write_errors: int = 0  # chunks lost to an OSError of the file
    flushes: int = 0


_STOP = object()
MAX_BATCH = 1024  # chunks joined into one write of the file


class LogWriter:
    """Appends chunks of bytes to `path` from a writer thread (its folder is created)."""

    def __init__(
        self,
        path: Path | str,
        *,
        truncate: bool = False,
        queue_size: int = 4096,
        flush_period_s: float = 1.0,
        opener: Opener = open_file,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_period_s = flush_period_s
        self.counters = WriterCounters()
        self._file = opener(self.path, "wb" if truncate else "ab")
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_size)
        self._closed = False
        self._flushed_at = 0  # chunks done when the file was last flushed
        self._lock = threading.Lock()  # put() against close(): nothing queued after the stop
        self._thread = threading.Thread(
            target=self._run, name=f"log-writer {self.path.name}", daemon=True
        )
        self._thread.start()
        atexit.register(self.close)

    @property
    def closed(self) -> bool:
        return self._closed

    def put(self, chunk: bytes) -> bool:
        """Queue `chunk` for writing; False (and counted as dropped) if the queue is full."""
        with self._lock:
            if self._closed:
                self.counters.dropped += 1
                return False
            try:
                self._queue.put_nowait(chunk)
            except queue.Full:
                self.counters.dropped += 1
                return False
            self.counters.queued += 1
            return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, flush, close the file (waits at most `timeout_s`)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        atexit.unregister(self.close)
        deadline_s = time.monotonic() + timeout_s
        # The thread is draining the queue, so room comes unless the file is stuck; if none
        # does, the thread stops anyway once it has drained the queue and sees `closed`.
        with contextlib.suppress(queue.Full):
            self._queue.put(_STOP, timeout=timeout_s)
        self._thread.join(max(0.0, deadline_s - time.monotonic()))
        if self._thread.is_alive():
            logger.warning(
                "%s: writer still busy after %.1f s at close; %d chunks unwritten",
                self.path,
                timeout_s,
                self.counters.queued - self.counters.written - self.counters.write_errors,
            )

    def wait_written(self, timeout_s: float = 5.0) -> bool:
        """Wait until every chunk queued so far is written and flushed (tests, tools; not for
        the event loop). False on timeout."""
        target = self.counters.queued
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done = self.counters.written + self.counters.write_errors
            if done >= target and self._flushed_at >= target:
                return True
            if not self._thread.is_alive():
                return False
            time.sleep(0.005)
        return False

    # ------------------------------------------------------------------ writer thread
    def _run(self) -> None:
        dirty = False
        last_flush_s = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=self.flush_period_s)
            except queue.Empty:
                item = None
            stop = item is _STOP or (item is None and self._closed)
            batch = [item] if isinstance(item, bytes) else []
            while not stop and len(batch) < MAX_BATCH:  # one write for what has queued up
                try:
                    more = self._queue.get_nowait()
                except queue.Empty:
                    break
                if isinstance(more, bytes):
                    batch.append(more)
                else:
                    stop = True
            if batch:
                self._write(batch)
                dirty = True
            if stop:
                break
            now_s = time.monotonic()
            if dirty and (self._queue.empty() or now_s - last_flush_s >= self.flush_period_s):
                self._flush()
                dirty = False
                last_flush_s = time.monotonic()
        self._flush()
        try:
            self._file.close()
        except OSError as exc:
            logger.warning("%s: close failed: %s", self.path, exc)

    def _write(self, batch: list[bytes]) -> None:
        try:
            self._file.write(b"".join(batch))
            self.counters.written += len(batch)
        except OSError as exc:
            if self.counters.write_errors == 0:
                logger.warning("%s: write failed: %s (further ones only counted)", self.path, exc)
            self.counters.write_errors += len(batch)

    def _flush(self) -> None:
        try:
            self._file.flush()
            self.counters.flushes += 1
        except OSError as exc:
            logger.warning("%s: flush failed: %s", self.path, exc)
        self._flushed_at = self.counters.written + self.counters.write_errors


class SlowFile:
    """A file on a simulated slow filesystem: every write and flush sleeps `delay_s` first (an
    SD card stalling under wear levelling). For tests and the bench."""

    def __init__(self, inner: BinarySink, delay_s: float) -> None:
        self._inner = inner
        self.delay_s = delay_s

    def write(self, data: bytes, /) -> int:
        time.sleep(self.delay_s)
        return self._inner.write(data)

    def flush(self) -> None:
        time.sleep(self.delay_s)
        self._inner.flush()

    def close(self) -> None:
        self._inner.close()


def slow_opener(delay_s: float) -> Opener:
    """An opener of `SlowFile`s: `LogWriter(path, opener=slow_opener(0.2))`."""

    def opener(path: Path, mode: str) -> BinarySink:
        return SlowFile(path.open(mode), delay_s)

    return opener
