"""An asyncio MAVLink 2 transport over UDP, TCP or a serial line; no blocking calls.

(Over 500 lines: three link kinds behind one class, and the receive path that must never raise,
with its bad-input counting, belong together.)

One `MavlinkTransport` owns one link (a `swarmcore.linkspec.LinkSpec`). It packs and parses with
pymavlink's generated codec (one codec per remote peer, so sequence numbers and parser state are
per peer; the signing replay table is one per link), delivers every good inbound message with the
peer it came from,
and counts bad input (garbage bytes, CRC errors, bad signatures, unknown ids) without ever raising
out of the receive path; those are logged at most once per few seconds.

Link kinds (`parse_link` strings):
    udpin:HOST:PORT   bind HOST:PORT; knows every peer it has heard; `send(msg)` answers the peer
                      that spoke last (nothing is sent before anyone spoke, as in pymavlink);
                      with signing required, the peer that last sent a correctly signed frame
    udpout:HOST:PORT  send to HOST:PORT first (PX4 SITL style); replies from anywhere are received
    tcp:HOST:PORT     connect to a TCP server (LinkError if nobody listens)
    tcpin:HOST:PORT   a TCP server; `send(msg)` goes to every connected client
    serial:DEV:BAUD   a tty opened non-blocking (termios raw mode), read with loop.add_reader

Usage:

    from swarmcore.linkspec import parse_link
    from swarmcore.mavlink import MavlinkTransport, mavlink2

    async with MavlinkTransport(parse_link("udpin:127.0.0.1:14540"),
                                system_id=255, component_id=190) as link:
        async for rx in link:                       # ends when the link is closed
            if rx.msg.get_type() == "HEARTBEAT":
                link.send(mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
                break

Signing: pass `signing=SigningConfig(key=..., require_signed=True)`; outgoing frames are signed
with strictly increasing 48-bit timestamps, inbound unsigned or wrongly signed frames are dropped
(counted in `stats.bad_signature`) unless their id is in `SigningConfig.allow_unsigned`. Inbound
signed frames: the signature is checked first, then the timestamp against the link's one replay
table (`swarmcore.mavlink.signing.ReplayTable`): a frame replayed from any source port, or an old
one, or one of this end's own frames reflected back, is dropped (also counted in
`stats.replayed`), and a forged frame stores nothing. Only a
correctly signed frame moves the udpin/tcpin reply peer (unsigned allow-listed frames are
delivered but do not).

Tap: `tap(direction, data, wall_time_s)` is called with "tx" and every frame sent and with "rx"
and every chunk received (a datagram, or what a stream read returned), before parsing. Use it to
write a .tlog. A tap that raises is logged and the link goes on.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import termios
import time
import tty
from collections import Counter
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Literal

from swarmcore.errors import LinkError
from swarmcore.linkspec import LinkSpec
from swarmcore.logsetup import RateLimitedLog
from swarmcore.mavlink.codec import MAVLinkMessage, mavlink2
from swarmcore.mavlink.signing import (
    ReplayTable,
    SigningClock,
    SigningConfig,
    VerifyingCodec,
    signing_timestamp_now,
)

_log = logging.getLogger(__name__)

Direction = Literal["rx", "tx"]
Peer = tuple[str, int]
TapCallback = Callable[[Direction, bytes, float], None]

MAX_PEERS = 64
_SERIAL_READ_BYTES = 4096


class LinkClosed(LinkError):
    """The transport was closed; no more messages will arrive."""


@dataclass(frozen=True, slots=True)
class Received:
    """One good inbound message, the peer it came from and its wall-clock arrival time."""

    msg: MAVLinkMessage
    peer: Peer
    rx_wall_s: float


@dataclass(slots=True)
class LinkStats:
    """Counters of one transport. `bad_frames` sums every kind of dropped input."""

    frames_rx: int = 0
    frames_tx: int = 0
    bytes_rx: int = 0
    bytes_tx: int = 0
    bad_prefix: int = 0
    bad_crc: int = 0
    bad_signature: int = 0
    bad_other: int = 0
    unknown_msgid: int = 0
    unknown_ids: Counter[int] = field(default_factory=Counter)  # by real message id
    queue_dropped: int = 0
    send_errors: int = 0
    # signed right, but a timestamp already seen or too old (dropped unless allow-listed)
    replayed: int = 0

    @property
    def bad_frames(self) -> int:
        return self.bad_prefix + self.bad_crc + self.bad_signature + self.bad_other + (
            self.unknown_msgid
        )


class LinkClosedSentinel:
    """Put on the queue when the link closes."""


_CLOSED = LinkClosedSentinel()


class MavlinkTransport:
    """A MAVLink 2 link: `send`, `recv` / `async for`, `stats`, `close`. See the module doc."""

    def __init__(
        self,
        spec: LinkSpec,
        *,
        system_id: int,
        component_id: int,
        signing: SigningConfig | None = None,
        tap: TapCallback | None = None,
        queue_size: int = 2048,
    ) -> None:
        if not 0 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise LinkError(f"system/component id out of range: {system_id}/{component_id}")
        self.spec = spec
        self.system_id = system_id
        self.component_id = component_id
        self.signing = signing
        self.stats = LinkStats()
        self._tap = tap
        self._queue: asyncio.Queue[Received | LinkClosedSentinel] = asyncio.Queue(queue_size)
        self._codecs: dict[Peer, mavlink2.MAVLink] = {}
        self._last_peer: Peer | None = None
        self._sign_clock = SigningClock()
        self._replay = ReplayTable()
        self._badlog = RateLimitedLog(_log, period_s=5.0)
        self._closed = False
        self._opened = False
        self._udp: asyncio.DatagramTransport | None = None
        self._server: asyncio.Server | None = None
        self._streams: dict[Peer, asyncio.Transport] = {}
        self._serial_fd: int | None = None
        self._serial_pending = bytearray()
        self._local: Peer = ("", 0)

    # ----------------------------------------------------------------- opening and closing
    async def __aenter__(self) -> MavlinkTransport:
        await self.open()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()

    async def open(self) -> None:
        """Bind, connect or open the device; LinkError (one line) when that is impossible."""
        if self._opened:
            return
        loop = asyncio.get_running_loop()
        spec = self.spec
        try:
            if spec.kind in ("udpin", "udpout"):
                if spec.kind == "udpin":
                    local: Peer = (spec.host, spec.port)
                else:
                    local = ("127.0.0.1" if spec.is_loopback else "0.0.0.0", 0)
                    self._last_peer = (self._resolve(spec.host), spec.port)
                udp, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=local
                )
                self._udp = udp
                self._local = udp.get_extra_info("sockname")[:2]
            elif spec.kind == "tcpin":
                self._server = await loop.create_server(
                    lambda: _StreamProtocol(self), host=spec.host, port=spec.port
                )
                self._local = self._server.sockets[0].getsockname()[:2]
            elif spec.kind == "tcp":
                stream, _ = await loop.create_connection(
                    lambda: _StreamProtocol(self), host=spec.host, port=spec.port
                )
                self._local = stream.get_extra_info("sockname")[:2]
            else:
                self._open_serial(loop)
        except OSError as exc:
            raise LinkError(f"cannot open {spec}: {exc.strerror or exc}") from exc
        self._opened = True
        _log.debug("opened %s (local %s)", spec, self._local)

    @staticmethod
    def _resolve(host: str) -> str:
        return "127.0.0.1" if host == "localhost" else host

    def _open_serial(self, loop: asyncio.AbstractEventLoop) -> None:
        spec = self.spec
        speed = getattr(termios, f"B{spec.baud}", None)
        if speed is None:
            raise LinkError(f"cannot open {spec}: unsupported baud rate {spec.baud}")
        fd = os.open(spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            if os.isatty(fd):
                tty.setraw(fd)
                attrs = termios.tcgetattr(fd)
                attrs[4] = attrs[5] = speed
                termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(fd)
            raise LinkError(f"cannot configure {spec}: {exc}") from exc
        self._serial_fd = fd
        self._last_peer = (spec.device, spec.baud)
        self._local = (spec.device, spec.baud)
        loop.add_reader(fd, self._serial_readable)

    async def close(self) -> None:
        """Close sockets and the device; pending and later `recv` calls end with LinkClosed."""
        if self._closed:
            return
        self._closed = True
        if self._udp is not None:
            self._udp.close()
        for stream in list(self._streams.values()):
            stream.close()
        self._streams.clear()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), timeout=1.0)
        if self._serial_fd is not None:
            loop = asyncio.get_running_loop()
            loop.remove_reader(self._serial_fd)
            loop.remove_writer(self._serial_fd)
            os.close(self._serial_fd)
            self._serial_fd = None
        self._put(_CLOSED)
        _log.debug("closed %s", self.spec)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def local_address(self) -> Peer:
        """The bound (host, port): the real port when the spec asked for an ephemeral one."""
        return self._local

    @property
    def peers(self) -> tuple[Peer, ...]:
        """Every remote peer this link knows (heard from, connected, or the udpout target)."""
        known = dict.fromkeys(self._codecs)
        if self._last_peer is not None:
            known.setdefault(self._last_peer, None)
        return tuple(known)

    @property
    def last_peer(self) -> Peer | None:
        """The peer `send(msg)` answers on udpin; the target on udpout, tcp and serial."""
        return self._last_peer

    # ----------------------------------------------------------------- sending
    def send(self, msg: MAVLinkMessage, peer: Peer | None = None) -> bool:
        """Pack and send `msg`; True if it went to at least one peer. Never raises on I/O errors.

        With `peer=None`: udpin -> the peer that spoke last; udpout/tcp/serial -> the remote end;
        tcpin -> every connected client.
        """
        if self._closed or not self._opened:
            return False
        if peer is not None:
            targets: list[Peer] = [peer]
        elif self.spec.kind == "tcpin":
            targets = list(self._streams)
        elif self._last_peer is not None:
            targets = [self._last_peer]
        else:
            targets = []
        sent = False
        for target in targets:
            sent = self._send_to(msg, target) or sent
        return sent

    def broadcast(self, msg: MAVLinkMessage) -> bool:
        """Send `msg` to every known peer."""
        sent = False
        for peer in self.peers:
            sent = self._send_to(msg, peer) or sent
        return sent

    def _send_to(self, msg: MAVLinkMessage, peer: Peer) -> bool:
        codec = self._codec_for(peer)
        signing = self.signing
        if signing is not None and signing.sign_outgoing:
            codec.signing.timestamp = self._sign_clock.next_timestamp(codec.signing.timestamp)
            own_stream = (signing.link_id, self.system_id, self.component_id)
            self._replay.note_sent(own_stream, codec.signing.timestamp)
        try:
            buf = msg.pack(codec)
        except Exception as exc:  # a field of the wrong type or range: the caller's bug
            self.stats.send_errors += 1
            self._badlog.warning("pack", time.monotonic(), "cannot pack %s: %s", msg, exc)
            return False
        codec.seq = (codec.seq + 1) % 256
        if not self._write(buf, peer):
            return False
        self.stats.frames_tx += 1
        self.stats.bytes_tx += len(buf)
        self._call_tap("tx", buf)
        return True

    def _write(self, buf: bytes, peer: Peer) -> bool:
        try:
            if self._udp is not None:
                self._udp.sendto(buf, peer)
            elif self._serial_fd is not None:
                self._serial_write(buf)
            else:
                stream = self._streams.get(peer)
                if stream is None or stream.is_closing():
                    return False
                stream.write(buf)
        except OSError as exc:
            self.stats.send_errors += 1
            self._badlog.warning("send", time.monotonic(), "send to %s failed: %s", peer, exc)
            return False
        return True

    def _serial_write(self, buf: bytes) -> None:
        assert self._serial_fd is not None
        if self._serial_pending:
            self._serial_pending += buf
            return
        try:
            written = os.write(self._serial_fd, buf)
        except BlockingIOError:
            written = 0
        if written < len(buf):
            self._serial_pending += buf[written:]
            asyncio.get_running_loop().add_writer(self._serial_fd, self._serial_writable)

    def _serial_writable(self) -> None:
        if self._serial_fd is None:
            return
        try:
            written = os.write(self._serial_fd, self._serial_pending)
        except BlockingIOError:
            return
        except OSError as exc:
            self.stats.send_errors += 1
            self._badlog.warning("send", time.monotonic(), "serial write failed: %s", exc)
            written = len(self._serial_pending)
        del self._serial_pending[:written]
        if not self._serial_pending:
            asyncio.get_running_loop().remove_writer(self._serial_fd)

    # ----------------------------------------------------------------- receiving
    async def recv(self) -> Received:
        """The next good inbound message; LinkClosed once the link is closed."""
        if self._closed and self._queue.empty():
            raise LinkClosed(f"{self.spec} is closed")
        item = await self._queue.get()
        if isinstance(item, LinkClosedSentinel):
            self._put(_CLOSED)  # wake any other waiter too
            raise LinkClosed(f"{self.spec} is closed")
        return item

    def recv_nowait(self) -> Received | None:
        """The next queued message, or None if none is waiting."""
        try:
            item = self._queue.get_nowait()
        except asyncio.QueueEmpty:
            return None
        if isinstance(item, LinkClosedSentinel):
            self._put(_CLOSED)
            return None
        return item

    async def __aiter__(self) -> AsyncIterator[Received]:
        while True:
            try:
                yield await self.recv()
            except LinkClosed:
                return

    def _codec_for(self, peer: Peer) -> mavlink2.MAVLink:
        codec = self._codecs.get(peer)
        if codec is not None:
            return codec
        if len(self._codecs) >= MAX_PEERS:
            for old in list(self._codecs):
                if old != self._last_peer and old not in self._streams:
                    del self._codecs[old]
                    break
        codec = VerifyingCodec(self.system_id, self.component_id, self._replay)
        signing = self.signing
        if signing is not None:
            codec.signing.secret_key = signing.key
            codec.signing.link_id = signing.link_id
            codec.signing.sign_outgoing = signing.sign_outgoing
            codec.signing.timestamp = signing_timestamp_now()
            if signing.require_signed:
                allowed = signing.allow_unsigned
                codec.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed
            else:
                codec.signing.allow_unsigned_callback = lambda _mav, _msg_id: True
        self._codecs[peer] = codec
        return codec

    def _data_received(self, data: bytes, peer: Peer, *, datagram: bool) -> None:
        """Parse bytes from `peer`; never raises (bad input is counted and logged)."""
        if self._closed:
            return
        now_wall_s = time.time()
        self.stats.bytes_rx += len(data)
        self._call_tap("rx", data)
        codec = self._codec_for(peer)
        replays_before = self._replay.replays_refused
        try:
            messages = codec.parse_buffer(data) or []
        except Exception as exc:  # pymavlink's robust parser should not raise; be sure anyway
            codec.buf = bytearray()
            codec.buf_index = 0
            self.stats.bad_other += 1
            self._badlog.warning("parse", time.monotonic(), "parser error from %s: %s", peer, exc)
            return
        if datagram and codec.buf_len() > 0:
            # A datagram holds whole frames: a partial one left over is a truncated frame.
            codec.buf = bytearray()
            codec.buf_index = 0
            codec.expected_length = mavlink2.HEADER_LEN_V1 + 2
            self.stats.bad_other += 1
            self._badlog.warning("trunc", time.monotonic(), "truncated frame from %s", peer)
        steers = False
        for msg in messages:
            if isinstance(msg, mavlink2.MAVLink_bad_data):
                self._count_bad(msg, peer)
            elif isinstance(msg, mavlink2.MAVLink_unknown):
                self._count_unknown(msg, peer)
            else:
                self.stats.frames_rx += 1
                steers = steers or self._authenticated(msg)
                self._put(Received(msg, peer, now_wall_s))
        self.stats.replayed += self._replay.replays_refused - replays_before
        if steers and self.spec.kind in ("udpin", "tcpin"):
            self._last_peer = peer

    def _authenticated(self, msg: MAVLinkMessage) -> bool:
        """May this delivered message move the reply peer? With signing required: only if signed
        (and so checked); an unsigned allow-listed frame is delivered but steers nothing."""
        signing = self.signing
        if signing is None or not signing.require_signed:
            return True
        return bool(msg.get_signed())

    def _count_unknown(self, msg: MAVLinkMessage, peer: Peer) -> None:
        """A well-formed frame of a message our dialect lacks (newer PX4 sends some): counted
        by its real id (pymavlink's get_msgId() is a placeholder, -2; the type is UNKNOWN_<id>)
        and logged once per id."""
        self.stats.unknown_msgid += 1
        tail = msg.get_type().rpartition("_")[2]
        msg_id = int(tail) if tail.isdigit() else -1
        self.stats.unknown_ids[msg_id] += 1
        if self.stats.unknown_ids[msg_id] == 1:
            _log.info("message id %d from %s is not in our MAVLink dialect: ignored (noted once)",
                        msg_id, peer)

    def _count_bad(self, msg: mavlink2.MAVLink_bad_data, peer: Peer) -> None:
        reason = str(getattr(msg, "reason", ""))
        if reason == "Bad prefix":
            self.stats.bad_prefix += 1
            kind = "garbage bytes"
        elif "CRC" in reason:
            self.stats.bad_crc += 1
            kind = "CRC error"
        elif "signature" in reason:
            self.stats.bad_signature += 1
            kind = "unsigned or badly signed frame"
        else:
            self.stats.bad_other += 1
            kind = "malformed frame"
        self._badlog.warning(
            kind, time.monotonic(), "dropped %s from %s on %s (%d bad frames so far)", kind, peer,
            self.spec, self.stats.bad_frames,
        )

    def _put(self, item: Received | LinkClosedSentinel) -> None:
        if self._queue.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                self._queue.get_nowait()
            self.stats.queue_dropped += 1
            self._badlog.warning(
                "queue", time.monotonic(), "receive queue full on %s: oldest dropped", self.spec
            )
        self._queue.put_nowait(item)

    def _call_tap(self, direction: Direction, data: bytes) -> None:
        if self._tap is None:
            return
        try:
            self._tap(direction, bytes(data), time.time())
        except Exception:
            self._badlog.warning("tap", time.monotonic(), "tap callback raised; link goes on")
            _log.debug("tap callback raised", exc_info=True)

    def _serial_readable(self) -> None:
        if self._serial_fd is None:
            return
        try:
            data = os.read(self._serial_fd, _SERIAL_READ_BYTES)
        except BlockingIOError:
            return
        except OSError as exc:
            # A pty whose other end is closed reports EIO; a real device may vanish.
            self._badlog.warning("serial", time.monotonic(), "serial read failed: %s", exc)
            return
        if data:
            self._data_received(data, self._local, datagram=False)

    # ----------------------------------------------------------------- stream bookkeeping
    def _stream_made(self, peer: Peer, stream: asyncio.Transport) -> None:
        if self._closed:
            stream.close()
            return
        self._streams[peer] = stream
        self._last_peer = peer
        _log.debug("%s: connected %s", self.spec, peer)

    def _stream_lost(self, peer: Peer) -> None:
        self._streams.pop(peer, None)
        self._codecs.pop(peer, None)
        if self._last_peer == peer and self.spec.kind == "tcpin":
            self._last_peer = next(iter(self._streams), None)
        if not self._closed:
            _log.info("%s: connection to %s lost", self.spec, peer)


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, owner: MavlinkTransport) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str | object, int]) -> None:
        peer: Peer = (str(addr[0]), int(addr[1]))
        self._owner._data_received(data, peer, datagram=True)

    def error_received(self, exc: Exception) -> None:
        owner = self._owner
        owner.stats.send_errors += 1
        owner._badlog.warning("udp", time.monotonic(), "%s: %s", owner.spec, exc)


class _StreamProtocol(asyncio.Protocol):
    def __init__(self, owner: MavlinkTransport) -> None:
        self._owner = owner
        self._peer: Peer = ("", 0)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        name = transport.get_extra_info("peername")
        self._peer = (str(name[0]), int(name[1]))
        self._owner._stream_made(self._peer, transport)

    def data_received(self, data: bytes) -> None:
        self._owner._data_received(data, self._peer, datagram=False)

    def connection_lost(self, exc: Exception | None) -> None:
        self._owner._stream_lost(self._peer)
