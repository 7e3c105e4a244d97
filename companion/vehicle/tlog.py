"""A .tlog flight log of the MAVLink traffic, written from the transport's raw tap.

The format is the one QGroundControl and MAVProxy write and MAVExplorer / pymavlink's
`mavutil.mavlink_connection("flight.tlog")` read: for every frame, 8 bytes of big-endian
microseconds since the Unix epoch, then the raw frame bytes. Both directions go into one file.

The tap hands over every frame sent and every chunk received (a datagram, or a stream read that may
hold partial or several frames, or garbage). Received chunks are cut into whole frames with a
logging-only pymavlink parser, one per direction, so every record is exactly one frame; bytes that
do not frame are counted and left out (a tlog reader would otherwise lose sync).

The file is written off the event loop (`swarmcore.logwriter.LogWriter`: a bounded queue and a
writer thread, flushed when idle and at least every second): the tap only frames and queues. A
full queue (a slow SD card) drops the frame and counts it (`frames_dropped`); it never blocks.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

from swarmcore.logwriter import LogWriter, Opener, open_file
from swarmcore.mavlink.codec import mavlink2, new_codec

logger = logging.getLogger(__name__)

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends frames to a .tlog file. Use `tap` as the transport's tap; `close()` at the end."""

    def __init__(
        self,
        path: Path | str,
        *,
        stream: bool = False,
        queue_size: int = 8192,
        flush_period_s: float = 1.0,
        opener: Opener = open_file,
    ) -> None:
        self.path = Path(path)
        self._writer = LogWriter(
            self.path, queue_size=queue_size, flush_period_s=flush_period_s, opener=opener
        )
        self._stream = stream  # a byte stream (TCP, serial): keep partial frames across chunks
        self._parser = new_codec(0, 0)
        self.bytes_unframed = 0

    @property
    def frames_written(self) -> int:
        """Frames accepted for writing."""
        return self._writer.counters.queued

    @property
    def frames_dropped(self) -> int:
        """Frames dropped because the writer's queue was full."""
        return self._writer.counters.dropped

    def write_frame(self, frame: bytes, wall_s: float) -> None:
        """One record: the timestamp, then the frame (queued; never blocks)."""
        self._writer.put(_TIMESTAMP.pack(int(wall_s * 1e6)) + bytes(frame))

    def tap(self, direction: str, data: bytes, wall_s: float) -> None:
        """The transport's tap: ("tx", one frame) or ("rx", a chunk)."""
        if direction == "tx":
            self.write_frame(data, wall_s)
            return
        try:
            messages = self._parser.parse_buffer(data) or []
        except Exception:
            logger.debug("tlog parser error", exc_info=True)
            messages = []
        for msg in messages:
            if isinstance(msg, mavlink2.MAVLink_bad_data):
                self.bytes_unframed += len(msg.get_msgbuf())
                continue
            self.write_frame(bytes(msg.get_msgbuf()), wall_s)
        if not self._stream and self._parser.buf_len() > 0:
            self.bytes_unframed += self._parser.buf_len()
            self._parser = new_codec(0, 0)

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until every frame queued so far is on the OS (tools, tests: not for the event
        loop, where the writer thread flushes at least every second)."""
        return self._writer.wait_written(timeout_s)

    def close(self) -> None:
        """Write what is queued, flush and close (idempotent)."""
        self._writer.close()
