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

Security is zenoh's own: `BusConfig.tls` (`TlsConfig`) puts every link on TLS with mutual
authentication (a peer without a certificate of the swarm's CA is refused in the handshake), and
`BusConfig.access_control` (`SwarmAccess`) has zenoh filter what each peer may publish by the
common name of its certificate (`swarm_access_control`): a drone only its own keys, the ground
station (`gs`) everything of the mission. Denied messages are dropped by the receiver (ingress).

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
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from swarmcore.errors import ConfigError, SwarmError
from swarmcore.keyfiles import read_private
from swarmcore.wire import Channel, Keys
from swarmcore.yamlfile import read_mapping, validated

logger = logging.getLogger(__name__)

T = TypeVar("T")


class BusError(SwarmError):
    """The bus could not be opened or used."""


GROUND_STATION_NAME = "gs"
"""The common name of the ground station's certificate (and its liveliness key's node)."""

DRONE_OWN_CHANNELS = (Channel.STATE, Channel.ALERT, Channel.PLAN_ACK)
"""What a drone publishes under its own key, `sar/<m>/drone/<id>/<channel>`; the rest of the
mission's keys (plans, commands) only the ground station may put."""


def drone_common_name(drone_id: int) -> str:
    """The common name of drone `drone_id`'s certificate: `drone3`."""
    return f"drone{drone_id}"


class TlsConfig(BaseModel):
    """zenoh's TLS transport: this node's certificate and key, the swarm's CA, mutual auth."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    ca_certificate: Path = Field(description="the swarm's CA certificate (PEM): peers must be "
                                             "signed by it")
    certificate: Path = Field(description="this node's certificate (PEM), signed by the CA")
    private_key: Path = Field(description="this node's private key (PEM, PKCS#8, mode 0600)")
    mutual: bool = Field(default=True, description="mutual TLS: refuse peers without a "
                                                   "certificate of the CA (zenoh enable_mtls)")
    verify_name: bool = Field(
        default=True,
        description="check that a peer's certificate names the address connected to (its SAN)",
    )

    def resolved(self, base: Path) -> TlsConfig:
        """The same with relative paths taken from `base` (a configuration file's folder)."""
        return self.model_copy(update={
            name: base / path for name in ("ca_certificate", "certificate", "private_key")
            if not (path := getattr(self, name)).is_absolute()
        })

    def checked(self) -> None:
        """ConfigError (one line) unless the three files are there, readable and PEM, and the
        private key is not readable by group or others."""
        for what, path in (("CA certificate", self.ca_certificate),
                           ("certificate", self.certificate)):
            data = _read(path, f"TLS {what}")
            try:
                x509.load_pem_x509_certificates(data)
            except ValueError:
                raise ConfigError(f"TLS {what} {path} is not a PEM certificate") from None
        data = read_private(self.private_key, "TLS private key",
                            missing="make it with `groundstation keys cert`")
        try:
            serialization.load_pem_private_key(data, password=None)
        except (ValueError, TypeError):
            raise ConfigError(f"TLS private key {self.private_key} is not an unencrypted PEM "
                              "private key") from None

    def to_zenoh(self) -> dict[str, Any]:
        """zenoh's `transport/link/tls` section (the same certificate to listen and connect)."""
        return {
            "root_ca_certificate": str(self.ca_certificate),
            "listen_certificate": str(self.certificate),
            "listen_private_key": str(self.private_key),
            "connect_certificate": str(self.certificate),
            "connect_private_key": str(self.private_key),
            "enable_mtls": self.mutual,
            "verify_name_on_connect": self.verify_name,
        }


def _read(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read the {what} {path}: {exc.strerror}") from None


class SwarmAccess(BaseModel):
    """Who may publish what (`swarm_access_control`), by certificate common name. Needs `tls`."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    drone_ids: list[int] = Field(min_length=1, description="the swarm's drones (certificates "
                                                          "`drone<id>`); others may publish "
                                                          "nothing")
    mission_id: str | None = Field(
        default=None, description="the mission whose keys are allowed (None: any mission)"
    )

    @field_validator("drone_ids")
    @classmethod
    def _check_ids(cls, ids: list[int]) -> list[int]:
        if any(i < 1 for i in ids) or len(set(ids)) != len(ids):
            raise ValueError("drone ids must be distinct and at least 1")
        return ids

    @field_validator("mission_id")
    @classmethod
    def _check_mission(cls, mission_id: str | None) -> str | None:
        if mission_id is not None:
            Keys(mission_id)  # ValueError if it is not a key segment
        return mission_id


def swarm_access_control(mission_id: str | None, drone_ids: list[int]) -> dict[str, Any]:
    """zenoh's `access_control` section for a swarm: the certificate of drone N (common name
    `drone<N>`) may put and declare liveliness only on its own keys (`sar/<m>/drone/N/state`,
    `alert`, `plan_ack`, `sar/<m>/alive/N`); the ground station's (`gs`) on every key of the
    mission (plans, `cmd`, its `alive/gs`). Every certificate of the list may subscribe to,
    query, and declare queryables (the drones' answers to late joiners, tagged by their sender)
    on anything under `sar/` (zenoh refuses a subscription whose key expression is wider than
    the rule's: a companion waiting for its first plan subscribes to `sar/*/drone/N/plan`).

    Publications are checked as they come in (`ingress`), against the certificate of the peer
    they came from: a sender's own rules are of no help against a sender that is not ours. What
    this node sends goes to every subject (`egress` allowed). Everything else (other keys, other
    certificates) is denied. `mission_id` None allows every mission (`sar/*/...`).
    """
    root = Keys(mission_id).root if mission_id is not None else "sar/*"
    publish = ["put", "delete", "liveliness_token"]
    watch = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "query",
             "reply", "declare_queryable"]  # queryables: the drones' answers to late joiners
    rules: list[dict[str, Any]] = [
        {"id": "watch", "messages": watch, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": ["sar/**"]},
        {"id": "send", "messages": publish, "flows": ["egress"], "permission": "allow",
         "key_exprs": [f"{root}/**"]},
        {"id": "gs_publishes", "messages": publish, "flows": ["ingress"], "permission": "allow",
         "key_exprs": [f"{root}/**"]},
    ]
    subjects: list[dict[str, Any]] = [
        {"id": GROUND_STATION_NAME, "cert_common_names": [GROUND_STATION_NAME]}
    ]
    policies: list[dict[str, Any]] = [
        {"id": "gs_publishes", "rules": ["gs_publishes"], "subjects": [GROUND_STATION_NAME]}
    ]
    for drone_id in sorted(drone_ids):
        name = drone_common_name(drone_id)
        own = [f"{root}/drone/{drone_id}/{channel.value}" for channel in DRONE_OWN_CHANNELS]
        rules.append({"id": f"{name}_publishes", "messages": publish, "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [*own, f"{root}/alive/{drone_id}"]})
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append({"id": f"{name}_publishes", "rules": [f"{name}_publishes"],
                         "subjects": [name]})
    policies.append({"id": "everyone", "rules": ["watch", "send"],
                     "subjects": [subject["id"] for subject in subjects]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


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
    tls: TlsConfig | None = Field(
        default=None, description="TLS with mutual authentication on every link (tls/ endpoints)"
    )
    access_control: SwarmAccess | None = Field(
        default=None, description="what each certificate may publish (needs `tls`)"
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

    @model_validator(mode="after")
    def _check_security(self) -> Self:
        if self.tls is not None:
            plain = [e for e in [*self.listen, *self.connect] if not e.startswith("tls/")]
            if plain:
                raise ValueError(f"with tls every endpoint is tls/ADDRESS:PORT, not {plain[0]}")
        if self.access_control is not None and self.tls is None:
            raise ValueError("access_control names peers by their certificates: it needs tls")
        return self

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BusConfig:
        return validated(cls, data, "bus configuration")

    @classmethod
    def from_file(cls, path: str | Path) -> BusConfig:
        """A YAML (or JSON) file holding these fields, optionally under a top-level `bus:` key.
        Relative certificate paths are taken from the file's folder."""
        data = read_mapping(path, "bus configuration")
        if isinstance(data.get("bus"), dict):
            data = data["bus"]
        config = cls.from_dict(data)
        if config.tls is not None:
            config = config.model_copy(update={"tls": config.tls.resolved(Path(path).parent)})
        return config

    def secured(self, tls: TlsConfig, access_control: SwarmAccess | None) -> BusConfig:
        """The same with `tls` and `access_control`, its tcp/ endpoints turned into tls/."""
        def to_tls(endpoints: list[str]) -> list[str]:
            return [f"tls/{e.removeprefix('tcp/')}" for e in endpoints]

        return BusConfig.model_validate({
            **self.model_dump(exclude={"tls", "access_control"}),
            "listen": to_tls(self.listen), "connect": to_tls(self.connect),
            "tls": tls, "access_control": access_control,
        })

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
        if self.tls is not None:
            self.tls.checked()
            settings["transport/link/tls"] = self.tls.to_zenoh()
            settings["transport/link/protocols"] = ["tls"]  # no plain link, even by scouting
        if self.access_control is not None:
            settings["access_control"] = swarm_access_control(
                self.access_control.mission_id, self.access_control.drone_ids
            )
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


class BusQuery:
    """A query received by a queryable (`Bus.declare_queryable`), handed to the event loop:
    its key expression, its parameters, and `reply` / `finish` (the querier's get ends once
    every queryable it reached has finished; `finish` is idempotent)."""

    def __init__(self, query: zenoh.Query) -> None:
        self._query = query
        self.key = str(query.key_expr)
        self._parameters = query.parameters
        self._done = False

    def parameter(self, name: str) -> str | None:
        """The value of the selector's parameter `name` (`key?name=value;...`), or None."""
        value = self._parameters.get(name)
        return None if value is None else str(value)

    def reply(self, key: str, payload: bytes, *, attachment: bytes | None = None) -> None:
        """Answer on `key` (it must match the query's key expression). BusError if zenoh
        refuses (the query finished, the session closed)."""
        if self._done:
            raise BusError("the query is finished")
        try:
            self._query.reply(key, payload, attachment=attachment)
        except zenoh.ZError as exc:
            raise BusError(f"cannot reply on {key}: {exc}") from exc

    def finish(self) -> None:
        """Tell zenoh this queryable has answered (the querier stops waiting for it)."""
        if self._done:
            return
        self._done = True
        with contextlib.suppress(Exception):  # a closed session: nothing to finalize
            self._query.drop()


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

    def declare_queryable(self, key_expr: str, maxsize: int = 64) -> Subscription[BusQuery]:
        """Queries on `key_expr`, as an `async for` of `BusQuery` (FIFO; a query arriving at a
        full queue is dropped, counted, and its querier gets no answer from here). Answer each
        with `reply`, then `finish` it."""
        self._check_open()
        inbox: _Inbox[BusQuery] = _Inbox(QueueMode.FIFO, maxsize)
        loop = self._loop

        def on_query(query: zenoh.Query) -> None:  # the bridge, as `_bridge` for samples
            if inbox._closed or loop.is_closed():
                return
            try:
                item = BusQuery(query)
            except Exception as exc:  # a callback must never raise into zenoh
                logger.warning("cannot convert a zenoh query: %r", exc)
                return
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(inbox.push, item.key, item)

        queryable = self._session.declare_queryable(key_expr, on_query)
        subscription = Subscription(inbox, queryable.undeclare)
        self._subscriptions.append(subscription)
        return subscription

    async def get(
        self, selector: str, *, timeout_s: float = 2.0, maxsize: int = 256
    ) -> list[BusSample]:
        """Query `selector` (`key_expr?name=value;...`) and return the answers (the replies'
        samples, attachments included) once every queryable reached has finished, or after
        `timeout_s`. At most `maxsize` answers are kept; error replies are skipped."""
        self._check_open()
        if not timeout_s > 0.0:
            raise ValueError("timeout_s must be positive")
        answers: list[BusSample] = []
        done = asyncio.Event()
        loop = self._loop

        def keep(sample: BusSample) -> None:
            if len(answers) < maxsize:
                answers.append(sample)

        def on_reply(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is None or loop.is_closed():
                return
            try:
                converted = _to_bus_sample(sample)
            except Exception as exc:  # a callback must never raise into zenoh
                logger.warning("cannot convert a zenoh reply: %r", exc)
                return
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(keep, converted)

        def on_done() -> None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(done.set)

        try:
            self._session.get(selector, zenoh.handlers.Callback(on_reply, on_done),
                              timeout=timeout_s)
        except zenoh.ZError as exc:
            raise BusError(f"cannot query {selector}: {exc}") from exc
        with contextlib.suppress(TimeoutError):  # zenoh ends it at timeout_s; a margin more
            await asyncio.wait_for(done.wait(), timeout_s + 1.0)
        await asyncio.sleep(0)  # replies scheduled just before the end are kept too
        return list(answers)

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
