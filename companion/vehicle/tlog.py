"""A .tlog flight log of the MAVLink traffic, written from the transport's raw tap.

The format is the one QGroundControl and MAVProxy write and MAVExplorer / pymavlink's
`mavutil.mavlink_connection("flight.tlog")` read: for every frame, 8 bytes of big-endian
microseconds since the Unix epoch, then the raw frame bytes. Both directions go into one file.

The tap hands over every frame sent and every chunk received (a datagram, or a stream read that may
hold partial or several frames, or garbage). Received chunks are cut into whole frames with a
logging-only pymavlink parser, one per direction, so every record is exactly one frame; bytes that
do not frame are counted and left out (a tlog reader would otherwise lose sync).
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path
from typing import BinaryIO

from swarmcore.mavlink.codec import mavlink2, new_codec

logger = logging.getLogger(__name__)

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends frames to a .tlog file. Use `tap` as the transport's tap; `close()` at the end."""

    def __init__(self, path: Path | str, *, stream: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = self.path.open("ab")
        self._stream = stream  # a byte stream (TCP, serial): keep partial frames across chunks
        self._parser = new_codec(0, 0)
        self.frames_written = 0
        self.bytes_unframed = 0
        self.flush_period_s = 1.0
        self._flushed_s = 0.0

    def write_frame(self, frame: bytes, wall_s: float) -> None:
        """One record: the timestamp, then the frame."""
        if self._file is None:
            return
        self._file.write(_TIMESTAMP.pack(int(wall_s * 1e6)))
        self._file.write(frame)
        self.frames_written += 1
        if wall_s - self._flushed_s >= self.flush_period_s:  # a killed process loses <= 1 s
            self._file.flush()
            self._flushed_s = wall_s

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

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
