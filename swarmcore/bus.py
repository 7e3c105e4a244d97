"""The zenoh bus façade: sessions from a typed configuration, `async for` subscriptions.

zenoh's Python API is synchronous and runs subscriber callbacks on its own threads. The only
bridge into asyncio here is `loop.call_soon_threadsafe(...)` from a callback that does nothing
else (it copies the payload bytes and hands them over). Every subscription has a bounded queue:

- `QueueMode.LATEST`: one slot per key, the newest sample replaces an unread one (state streams);
- `QueueMode.FIFO`: first in, first out, up to `maxsize`; a sample arriving at a full queue is
  dropped and counted (commands, alerts, liveliness changes).

Closing: subscribers and tokens are undeclared before the session is closed, and a callback that
fires after its subscription or loop is closed does nothing.

Defaults never leave the machine: peer mode, multicast scouting off, listening on
tcp/127.0.0.1 only (an ephemeral port unless told). Field set-ups are configured from a file
(`BusConfig.from_file`), see docs/comms.md.

    async with Bus.open(BusConfig(listen=["tcp/127.0.0.1:7447"])) as bus:
        bus.put("sar/m1/drone/1/state", payload)
        async with bus.subscribe("sar/m1/drone/*/state", QueueMode.LATEST) as sub:
            async for sample in sub:
                ...
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import threading
from collections import OrderedDict
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import Any, Generic, Literal, Self, TypeVar

import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator

from swarmcore.errors import ConfigError, SwarmError
from swarmcore.yamlfile import read_mapping, validated

logger = logging.getLogger(__name__)

T = TypeVar("T")


class BusError(SwarmError):
    """The bus could not be opened or used."""


class BusConfig(BaseModel):
    """How this node joins the zenoh network. The defaults stay on the loopback interface."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client", "router"] = Field(
        default="peer", description="peer: talk directly to other peers; client: through a router"
    )
    listen: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:0"],
        description="endpoints to listen on, e.g. tcp/127.0.0.1:7447 (port 0: any free port)",
    )
    connect: list[str] = Field(
        default_factory=list, description="endpoints of peers or routers to connect to"
    )
    multicast_scouting: bool = Field(
        default=False, description="find peers by UDP multicast on the LAN (off: only `connect`)"
    )
    multicast_interface: str | None = Field(
        default=None,
        description="interface for multicast scouting, e.g. wlan0 (None: zenoh's choice)",
    )
    gossip_scouting: bool = Field(
        default=True, description="learn peers from peers already connected"
    )
    lease_ms: int | None = Field(
        default=None,
        gt=0,
        description="link lease: a frozen peer is declared gone after it (zenoh: 10 s)",
    )
    extra: dict[str, Any] = Field(
        default_factory=dict, description="further zenoh settings, path -> value (json5 paths)"
    )

    @field_validator("listen", "connect")
    @classmethod
    def _check_endpoints(cls, endpoints: list[str]) -> list[str]:
        for endpoint in endpoints:
            proto, sep, address = endpoint.partition("/")
            if not sep or not proto or not address:
                raise ValueError(f"endpoint {endpoint!r} is not PROTO/ADDRESS:PORT")
        return endpoints

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BusConfig:
        return validated(cls, data, "bus configuration")

    @classmethod
    def from_file(cls, path: str | Path) -> BusConfig:
        """A YAML (or JSON) file holding these fields, optionally under a top-level `bus:` key."""
        data = read_mapping(path, "bus configuration")
        if isinstance(data.get("bus"), dict):
            data = data["bus"]
        return cls.from_dict(data)

    def to_zenoh(self) -> zenoh.Config:
        config = zenoh.Config()
        settings: dict[str, Any] = {
            "mode": self.mode,
            "listen/endpoints": self.listen,
            "connect/endpoints": self.connect,
            "scouting/multicast/enabled": self.multicast_scouting,
            "scouting/gossip/enabled": self.gossip_scouting,
        }
        if self.multicast_interface is not None:
            settings["scouting/multicast/interface"] = self.multicast_interface
        if self.lease_ms is not None:
            settings["transport/link/tx/lease"] = self.lease_ms
        settings.update(self.extra)
        for path, value in settings.items():
            try:
                config.insert_json5(path, json.dumps(value))
            except Exception as exc:  # zenoh raises its own ZError for unknown keys/values
                raise ConfigError(f"zenoh rejects {path} = {value!r}: {exc}") from None
        return config


class QueueMode(StrEnum):
    LATEST = "latest"
    FIFO = "fifo"


@dataclass(frozen=True, slots=True)
class BusSample:
    """A sample as received: its key, its payload bytes, whether it was put or deleted, and the
    attachment it carried (swarmcore.nodeauth puts the sender's tags there)."""

    key: str
    payload: bytes
    deleted: bool = False
    attachment: bytes | None = None


@dataclass(frozen=True, slots=True)
class LivelinessChange:
    """A liveliness token appeared (`alive`) or vanished (peer closed, killed, or lease expired)."""

    key: str
    alive: bool


class _Inbox(Generic[T]):
    """The asyncio side of a subscription: a bounded queue fed from the event loop's thread."""

    def __init__(self, mode: QueueMode, maxsize: int) -> None:
        self.mode = mode
        self.maxsize = maxsize
        self.dropped = 0  # samples lost to a full queue (FIFO) or to too many keys (LATEST)
        self.received = 0
        self._fifo: asyncio.Queue[T] = asyncio.Queue()
        self._latest: OrderedDict[str, T] = OrderedDict()
        self._ready = asyncio.Event()
        self._closed = False

    def push(self, key: str, item: T) -> None:
        """Runs on the event loop (scheduled by call_soon_threadsafe)."""
        if self._closed:
            return
        self.received += 1
        if self.mode is QueueMode.FIFO:
            if self._fifo.qsize() >= self.maxsize:
                self.dropped += 1
                return
            self._fifo.put_nowait(item)
        else:
            if key in self._latest:
                self._latest.move_to_end(key)
            elif len(self._latest) >= self.maxsize:
                self._latest.popitem(last=False)
                self.dropped += 1
            self._latest[key] = item
        self._ready.set()

    def get_nowait(self) -> T | None:
        if self.mode is QueueMode.FIFO:
            return None if self._fifo.empty() else self._fifo.get_nowait()
        if not self._latest:
            return None
        _, item = self._latest.popitem(last=False)
        return item

    async def get(self) -> T | None:
        """The next item, or None once closed."""
        while not self._closed:
            item = self.get_nowait()
            if item is not None:
                return item
            self._ready.clear()
            await self._ready.wait()
        return None

    def close(self) -> None:
        self._closed = True
        self._ready.set()


class Subscription(Generic[T]):
    """An `async for` view of a zenoh subscriber; iteration ends when the subscription closes."""

    def __init__(self, inbox: _Inbox[T], undeclare: Callable[[], None]) -> None:
        self._inbox = inbox
        self._undeclare = undeclare
        self._closed = False

    @property
    def dropped(self) -> int:
        """Samples lost to a full queue."""
        return self._inbox.dropped

    @property
    def received(self) -> int:
        return self._inbox.received

    def get_nowait(self) -> T | None:
        """The next queued item without waiting, or None."""
        return self._inbox.get_nowait()

    async def get(self) -> T | None:
        """The next item (waits), or None once closed."""
        return await self._inbox.get()

    def __aiter__(self) -> AsyncIterator[T]:
        return self._iterate()

    async def _iterate(self) -> AsyncIterator[T]:
        while (item := await self._inbox.get()) is not None:
            yield item

    def close(self) -> None:
        """Undeclare the zenoh subscriber, then end iteration. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._undeclare()
        except Exception as exc:  # undeclaring on a closed session is documented as a no-op
            logger.debug("undeclare failed: %s", exc)
        self._inbox.close()

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _bridge(
    loop: asyncio.AbstractEventLoop,
    inbox: _Inbox[T],
    convert: Callable[[zenoh.Sample], T | None],
) -> Callable[[zenoh.Sample], None]:
    """A zenoh callback: converts a sample on the zenoh thread, hands the result to the loop.

    A conversion that returns None (a decoder dropping a bad message) queues nothing, so bad
    input never takes a queue slot from good input.
    """

    def on_sample(sample: zenoh.Sample) -> None:
        if inbox._closed or loop.is_closed():
            return
        try:
            item = convert(sample)
            key = str(sample.key_expr)
        except Exception as exc:  # a callback must never raise into zenoh
            logger.warning("cannot convert a zenoh sample: %r", exc)
            return
        if item is None:
            return
        # The loop may close between the check and the call: it then raises RuntimeError.
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(inbox.push, key, item)

    return on_sample


def _to_bus_sample(sample: zenoh.Sample) -> BusSample:
    deleted = sample.kind == zenoh.SampleKind.DELETE
    payload = b"" if deleted else sample.payload.to_bytes()
    attachment = None if sample.attachment is None else sample.attachment.to_bytes()
    return BusSample(str(sample.key_expr), payload, deleted, attachment)


def _identity(sample: BusSample) -> BusSample:
    return sample


def _to_liveliness(sample: zenoh.Sample) -> LivelinessChange:
    return LivelinessChange(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)


class Bus:
    """One zenoh session with asyncio-friendly subscriptions. Open with `async with Bus.open()`."""

    def __init__(self, session: zenoh.Session, loop: asyncio.AbstractEventLoop) -> None:
        self._session = session
        self._loop = loop
        self._subscriptions: list[Subscription[Any]] = []
        self._tokens: list[zenoh.LivelinessToken] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._lock = threading.Lock()
        self._closed = False

    @classmethod
    def open(cls, config: BusConfig | None = None) -> _BusOpener:
        """An async context manager that opens a session and closes it cleanly on exit."""
        return _BusOpener(config or BusConfig())

    @classmethod
    async def connect(cls, config: BusConfig | None = None) -> Bus:
        """Open a session (off the event loop: opening may wait on the network)."""
        zconfig = (config or BusConfig()).to_zenoh()
        try:
            session = await asyncio.to_thread(zenoh.open, zconfig)
        except Exception as exc:
            raise BusError(f"cannot open a zenoh session: {exc}") from exc
        return cls(session, asyncio.get_running_loop())

    @property
    def zid(self) -> str:
        return str(self._session.zid())

    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session has a transport to."""
        return [str(zid) for zid in self._session.info.peers_zid()]

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("the bus is closed")

    def put(
        self, key: str, payload: bytes, *, express: bool = False, attachment: bytes | None = None
    ) -> None:
        """Publish `payload` (with `attachment`, if any) on `key` (a declared publisher per key,
        reused). Does not block (congestion control DROP). Raises BusError if the bus is closed
        or zenoh refuses."""
        self._check_open()
        try:
            publisher = self._publishers.get(key)
            if publisher is None:
                publisher = self._session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.DROP, express=express
                )
                self._publishers[key] = publisher
            publisher.put(payload, attachment=attachment)
        except zenoh.ZError as exc:
            raise BusError(f"cannot publish on {key}: {exc}") from exc

    def subscribe(
        self, key_expr: str, mode: QueueMode = QueueMode.FIFO, maxsize: int = 256
    ) -> Subscription[BusSample]:
        """Samples on `key_expr` (wildcards allowed), queued as `mode` says."""
        return self.subscribe_decoded(key_expr, _identity, mode, maxsize)

    def subscribe_decoded(
        self,
        key_expr: str,
        decode: Callable[[BusSample], T | None],
        mode: QueueMode = QueueMode.FIFO,
        maxsize: int = 256,
    ) -> Subscription[T]:
        """As `subscribe`, with `decode` run on every sample on zenoh's thread (it must be
        thread-safe and quick); what it returns is queued, None is not."""
        self._check_open()
        inbox: _Inbox[T] = _Inbox(mode, maxsize)

        def convert(sample: zenoh.Sample) -> T | None:
            return decode(_to_bus_sample(sample))

        subscriber = self._session.declare_subscriber(key_expr, _bridge(self._loop, inbox, convert))
        subscription = Subscription(inbox, subscriber.undeclare)
        self._subscriptions.append(subscription)
        return subscription

    def declare_token(self, key: str) -> None:
        """A liveliness token on `key`, alive as long as this session (undeclared on close)."""
        self._check_open()
        self._tokens.append(self._session.liveliness().declare_token(key))

    def subscribe_liveliness(
        self, key_expr: str, *, history: bool = True, maxsize: int = 256
    ) -> Subscription[LivelinessChange]:
        """Tokens appearing and vanishing on `key_expr`; `history` reports those already alive."""
        self._check_open()
        inbox: _Inbox[LivelinessChange] = _Inbox(QueueMode.FIFO, maxsize)
        subscriber = self._session.liveliness().declare_subscriber(
            key_expr, _bridge(self._loop, inbox, _to_liveliness), history=history
        )
        subscription = Subscription(inbox, subscriber.undeclare)
        self._subscriptions.append(subscription)
        return subscription

    def _undeclare_all(self) -> bool:
        """Undeclare subscribers, tokens and publishers; False if already closed."""
        with self._lock:
            if self._closed:
                return False
            self._closed = True
        for subscription in self._subscriptions:
            subscription.close()
        entities: list[zenoh.LivelinessToken | zenoh.Publisher] = [
            *self._tokens,
            *self._publishers.values(),
        ]
        for entity in entities:
            try:
                entity.undeclare()
            except Exception as exc:
                logger.debug("undeclare failed: %s", exc)
        return True

    def close(self) -> None:
        """Undeclare everything, then close the session (blocks until zenoh is done)."""
        if self._undeclare_all():
            self._session.close()

    async def aclose(self) -> None:
        """As `close`, with the session closed off the event loop. Idempotent."""
        if self._undeclare_all():
            await asyncio.to_thread(self._session.close)


class _BusOpener:
    def __init__(self, config: BusConfig) -> None:
        self._config = config
        self._bus: Bus | None = None

    async def __aenter__(self) -> Bus:
        self._bus = await Bus.connect(self._config)
        return self._bus

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._bus is not None:
            await self._bus.aclose()
