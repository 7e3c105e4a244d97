"""Versioned, validated wire messages between drones and the ground station, and their keys.

Every message is a JSON object with the schema version `v`, a `type` tag and the sending node's
id `sender` (drones 1..250; the ground station is `GROUND_STATION_ID` = 0). Positions are in the
mission ENU frame (metres, origin = the plan's geodetic origin), yaw in radians CCW from east.

Key expressions (`<m>` is the mission id, `<id>` a drone's system id):

    sar/<m>/drone/<id>/state      DroneState, or DroneStatus (no fresh pose), from <id>, at a rate
    sar/<m>/drone/<id>/alert      TargetAlert      from drone <id>
    sar/<m>/drone/<id>/plan       PlanOffer        from the ground station, for drone <id>
    sar/<m>/drone/<id>/plan_ack   PlanAck          from drone <id>
    sar/<m>/drone/<id>/cmd        MissionStart | MissionCommand, from the ground station, for <id>
    sar/<m>/cmd                   MissionStart | MissionCommand, from the ground station, for all
    sar/<m>/alive/<id>            liveliness token of drone <id> (`gs` for the ground station)
    sar/<m>/drone/<id>/known      KnownState, drone <id>'s answer to a query (what it knows)

Decoding never raises: `WireDecoder.decode` returns the message or None and counts every drop by
reason (`DropReason`).
"""

from __future__ import annotations

import json
import math
import re
import threading
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Annotated, Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

SCHEMA_VERSION: Literal[1] = 1
GROUND_STATION_ID = 0
MAX_DRONE_ID = 250
MAX_PAYLOAD_BYTES = 1024 * 1024  # a plan is the largest message; anything bigger is refused

DroneId = Annotated[int, Field(ge=1, le=MAX_DRONE_ID, description="a drone's MAVLink system id")]
NodeId = Annotated[int, Field(ge=0, le=MAX_DRONE_ID, description="0 = ground station")]
TargetId = Annotated[str, Field(pattern=r"^T\d{3}-\d{4}$", description="see make_target_id")]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
Seq = Annotated[int, Field(ge=0, lt=2**63)]


class Phase(StrEnum):
    """A drone's mission phase as its teammates and the ground station see it."""

    WAIT = "wait"  # waiting for plan, vehicle and (optionally) the start command
    TAKEOFF = "takeoff"
    PATROL = "patrol"  # Phase 1: tracking w(t)
    INSPECT = "inspect"  # Phase 2: orbiting a suspected target
    IDENTIFY = "identify"  # Phase 3: on the ring around a confirmed target
    RETURN = "return"
    LAND = "land"
    LANDED = "landed"
    LINK_LOST = "link_lost"  # the MAVLink link to its own autopilot is down
    AWAIT_SWAP = "await_swap"  # landed home on energy, waiting for a fresh battery and RESUME


class AlertKind(StrEnum):
    SUSPECTED = "suspected"  # Phase 2 starts: a target stayed in view for m frames
    CONFIRMED = "confirmed"  # Phase 2 ended with enough views: recruits teammates (Phase 3)
    IDENTIFIED = "identified"  # the ring held the target in view for the set time
    DISMISSED = "dismissed"  # Phase 2 ended without enough views: a false positive


class CommandKind(StrEnum):
    ABORT = "abort"  # stop the mission, land where you are
    RETURN = "return"  # stop the mission, fly home and land
    RESUME = "resume"  # take the vehicle back from a pilot (or a spent failsafe) and go on


class ControlHolder(StrEnum):
    """Who flies a drone's vehicle, as its companion sees it."""

    NONE = "none"  # nobody has asked yet (on the ground), or the companion let go (landing)
    COMPANION = "companion"  # the vehicle follows the companion's setpoints
    PILOT = "pilot"  # a mode change the companion did not ask for: a pilot, a GCS, the
    # autopilot's own RTL / LAND; the companion keeps off until the operator resumes
    FAILSAFE = "failsafe"  # the autopilot's hold after the companion's own setpoint stall


class PatrolProgress(BaseModel):
    """How far along its patrol a drone is: the patrol clock's tau (companion.mission.types.
    PatrolClock) of the plan's trajectory, from its start_time_s to end_time_s."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    tau_s: float = Field(description="patrol time reached (where it broke off, when paused)")
    end_s: float = Field(description="the trajectory's end time: the patrol is done there")
    done: bool = Field(default=False, description="the patrol is finished")


MAX_POSE_AGE_S = 1.0
"""A pose older than this is not published, and a received one is not used."""


class WireModel(BaseModel):
    """Common fields and strictness of every wire message."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    v: Literal[1] = SCHEMA_VERSION
    sender: NodeId
    seq: Seq = 0
    t_s: float = Field(description="sender's mission clock, seconds (not comparable across nodes)")


class DroneState(WireModel):
    """A drone's state in the mission frame, published at a fixed rate."""

    type: Literal["state"] = "state"
    sender: DroneId
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    phase: Phase
    battery_frac: Fraction = Field(description="remaining battery, 0..1")
    target_id: TargetId | None = Field(
        default=None, description="target it inspects or rings, if any"
    )
    pose_age_s: float = Field(
        default=0.0, ge=0.0, le=MAX_POSE_AGE_S, description="age of the pose when published"
    )
    control: ControlHolder = ControlHolder.NONE
    patrol: PatrolProgress | None = Field(
        default=None, description="patrol progress; absent from senders that do not report it"
    )
    refused: dict[Annotated[str, Field(max_length=32)], Annotated[int, Field(ge=0)]] = Field(
        default_factory=dict, max_length=16,
        description="ground station messages this drone refused so far (swarmcore.auth), by "
        "DropReason value",
    )


class DroneStatus(WireModel):
    """A drone's state without a pose, on the state key: its companion has no fresh position
    (vehicle link lost, telemetry stale). Teammates forget its last pose at once."""

    type: Literal["status"] = "status"
    sender: DroneId
    phase: Phase
    battery_frac: Fraction | None = None
    target_id: TargetId | None = None
    control: ControlHolder = ControlHolder.NONE
    reason: str = Field(default="", max_length=200)
    patrol: PatrolProgress | None = None
    refused: dict[Annotated[str, Field(max_length=32)], Annotated[int, Field(ge=0)]] = Field(
        default_factory=dict, max_length=16
    )


class TargetAlert(WireModel):
    """A target's status as one drone reports it."""

    type: Literal["alert"] = "alert"
    kind: AlertKind
    target_id: TargetId
    x_m: float
    y_m: float
    z_m: float = 0.0
    confidence: Fraction
    detector: DroneId = Field(description="the drone that first detected the target")
    ring_radius_m: float | None = Field(default=None, gt=0.0, description="CONFIRMED: ring radius")


class Auth(BaseModel):
    """The ground station's signature of a plan offer or command (swarmcore.auth).

    The Ed25519 signature covers the whole message with `sig` empty, so `to` (the key
    expression it was signed for: the mission's broadcast key or one drone's key), `unix_s`
    (its wall-clock time of signing) and the message's `seq` are bound to it."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    to: str = Field(max_length=200, description="the key expression it was signed for")
    unix_s: float = Field(ge=0.0, description="UTC seconds at signing")
    sig: str = Field(default="", max_length=256, description="Ed25519 signature, hex")


class PlanOffer(WireModel):
    """A plan for one drone; the plan document itself is opaque here (swarmcore.plan reads it)."""

    type: Literal["plan"] = "plan"
    mission_id: str = Field(min_length=1, max_length=64)
    drone_id: DroneId
    digest: str = Field(
        pattern=r"^[0-9a-f]{64}$",
        description="sha256 hex naming the plan carried (e.g. swarmcore.plan.drone_digest)",
    )
    plan_text: str = Field(max_length=MAX_PAYLOAD_BYTES)
    auth: Auth | None = Field(default=None, description="the ground station's signature")


class PlanAck(WireModel):
    type: Literal["plan_ack"] = "plan_ack"
    sender: DroneId
    digest: str = Field(pattern=r"^[0-9a-f]{64}$")
    accepted: bool
    reason: str = Field(default="", max_length=500)


class MissionStart(WireModel):
    """Start the mission at `start_unix_s` (UTC seconds); a time in the past means now."""

    type: Literal["start"] = "start"
    start_unix_s: float = Field(ge=0.0)
    auth: Auth | None = Field(default=None, description="the ground station's signature")


class MissionCommand(WireModel):
    type: Literal["command"] = "command"
    kind: CommandKind
    reason: str = Field(default="", max_length=500)
    auth: Auth | None = Field(default=None, description="the ground station's signature")


class KnownTarget(BaseModel):
    """One target as a drone knows it: the furthest status it heard of (its own alerts and
    its teammates'), with the estimate of that report."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    target_id: TargetId
    kind: AlertKind
    x_m: float
    y_m: float
    z_m: float = 0.0
    confidence: Fraction
    detector: DroneId = Field(description="the drone that first detected the target")
    ring_radius_m: float | None = Field(default=None, gt=0.0)
    reporter: DroneId = Field(description="the drone whose alert this status came from")


MAX_KNOWN_TARGETS = 256


class KnownState(WireModel):
    """A drone's answer to "what do you know" (a zenoh query on its `known` key): the targets
    it knows, its latest state, the start and last command it accepted. Late joiners (a
    restarted companion, a monitor started late) learn the mission's state from these."""

    type: Literal["known"] = "known"
    sender: DroneId
    nonce: str = Field(pattern=r"^[0-9a-f]{16,64}$",
                       description="the asker's nonce, from the query's parameters")
    targets: list[KnownTarget] = Field(default_factory=list, max_length=MAX_KNOWN_TARGETS)
    state: Annotated[DroneState | DroneStatus, Field(discriminator="type")] | None = Field(
        default=None, description="the latest state it published, if any"
    )
    started_unix_s: float | None = Field(
        default=None, ge=0.0, description="the start time of the MissionStart it accepted"
    )
    command: CommandKind | None = Field(
        default=None, description="the last MissionCommand it accepted"
    )

    @model_validator(mode="after")
    def _own_state(self) -> Self:
        if self.state is not None and self.state.sender != self.sender:
            raise ValueError("a drone answers with its own state only")
        return self


SignedMessage = PlanOffer | MissionStart | MissionCommand
"""What only the ground station may send: accepted only when signed by its key."""


WireMessage = Annotated[
    DroneState
    | DroneStatus
    | TargetAlert
    | PlanOffer
    | PlanAck
    | MissionStart
    | MissionCommand
    | KnownState,
    Field(discriminator="type"),
]
_ADAPTER: TypeAdapter[WireMessage] = TypeAdapter(WireMessage)


def encode(message: WireModel) -> bytes:
    """The message as UTF-8 JSON bytes."""
    return message.model_dump_json().encode()


# -- keys ------------------------------------------------------------------------------------

_SEGMENT = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class Channel(StrEnum):
    STATE = "state"
    ALERT = "alert"
    PLAN = "plan"
    PLAN_ACK = "plan_ack"
    CMD = "cmd"
    KNOWN = "known"  # a queryable: the drone's answer to late joiners


# Which message types each channel carries and who may send them there.
_CHANNEL_TYPES: dict[Channel, tuple[type[WireModel], ...]] = {
    Channel.STATE: (DroneState, DroneStatus),
    Channel.ALERT: (TargetAlert,),
    Channel.PLAN: (PlanOffer,),
    Channel.PLAN_ACK: (PlanAck,),
    Channel.CMD: (MissionStart, MissionCommand),
    Channel.KNOWN: (KnownState,),
}
_FROM_GROUND = {Channel.PLAN, Channel.CMD}


@dataclass(frozen=True, slots=True)
class KeyInfo:
    """What a key says: its channel and the drone it names (None for mission-wide commands)."""

    channel: Channel
    drone_id: int | None


@dataclass(frozen=True, slots=True)
class Keys:
    """Key expressions of one mission."""

    mission: str

    def __post_init__(self) -> None:
        if not _SEGMENT.match(self.mission):
            raise ValueError(f"mission id {self.mission!r} must match {_SEGMENT.pattern}")

    @property
    def root(self) -> str:
        return f"sar/{self.mission}"

    def drone(self, drone_id: int, channel: Channel) -> str:
        return f"{self.root}/drone/{drone_id}/{channel.value}"

    def all_drones(self, channel: Channel) -> str:
        return f"{self.root}/drone/*/{channel.value}"

    @property
    def broadcast_cmd(self) -> str:
        return f"{self.root}/cmd"

    def alive(self, node: int | str) -> str:
        return f"{self.root}/alive/{node}"

    @property
    def all_alive(self) -> str:
        return f"{self.root}/alive/*"

    def parse(self, key: str) -> KeyInfo | None:
        """The channel and drone id a key names, or None if it is not one of this mission's."""
        prefix = self.root + "/"
        if not key.startswith(prefix):
            return None
        parts = key[len(prefix) :].split("/")
        if parts == ["cmd"]:
            return KeyInfo(Channel.CMD, None)
        if len(parts) != 3 or parts[0] != "drone" or not parts[1].isdigit():
            return None
        try:
            channel = Channel(parts[2])
        except ValueError:
            return None
        return KeyInfo(channel, int(parts[1]))

    def parse_alive(self, key: str) -> int | None:
        """The drone id of a liveliness key, or None (ground station or not ours)."""
        prefix = self.root + "/alive/"
        tail = key[len(prefix) :] if key.startswith(prefix) else ""
        return int(tail) if tail.isdigit() else None


# -- decoding --------------------------------------------------------------------------------


class DropReason(StrEnum):
    TOO_LARGE = "too_large"
    NOT_JSON = "not_json"  # not UTF-8, not JSON, or not a JSON object
    WRONG_VERSION = "wrong_version"
    NON_FINITE = "non_finite"  # NaN or infinity anywhere in the message
    BAD_SCHEMA = "bad_schema"  # fails validation of its type
    UNKNOWN_KEY = "unknown_key"  # not a key of this mission
    WRONG_CHANNEL = "wrong_channel"  # a valid message of a type this key does not carry
    SPOOFED_SENDER = "spoofed_sender"  # sender differs from the one the key names
    STALE_SEQ = "stale_seq"  # counted by consumers that order a sender's messages
    QUEUE_FULL = "queue_full"  # counted by consumers whose inbound queue overflowed
    # a plan offer or command refused by swarmcore.auth.Verifier (never executed):
    NO_TRUSTED_KEY = "no_trusted_key"  # this drone holds no ground station key
    UNSIGNED = "unsigned"
    MALFORMED_SIGNATURE = "malformed_signature"
    BAD_SIGNATURE = "bad_signature"  # not signed by the trusted key, or altered
    WRONG_TARGET = "wrong_target"  # signed for another mission's or drone's key
    OUTSIDE_WINDOW = "outside_window"  # signed too long ago (or in the future)
    REPLAYED = "replayed"  # a sequence number not above the last accepted on that key


AUTH_REFUSALS = frozenset({
    DropReason.NO_TRUSTED_KEY, DropReason.UNSIGNED, DropReason.MALFORMED_SIGNATURE,
    DropReason.BAD_SIGNATURE, DropReason.WRONG_TARGET, DropReason.OUTSIDE_WINDOW,
    DropReason.REPLAYED,
})
"""The drop reasons of swarmcore.auth: a ground station message refused."""


def _has_non_finite(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, dict):
        return any(_has_non_finite(v) for v in value.values())
    if isinstance(value, list):
        return any(_has_non_finite(v) for v in value)
    return False


class WireDecoder:
    """Decodes payloads received on this mission's keys; counts what it drops, never raises.

    Thread-safe: zenoh may call `decode` from several of its threads at once.
    """

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self._drops: Counter[str] = Counter()
        self._accepted = 0
        self._lock = threading.Lock()

    @property
    def drops(self) -> Counter[str]:
        """A copy of the counts of dropped messages by `DropReason` value."""
        with self._lock:
            return Counter(self._drops)

    @property
    def accepted(self) -> int:
        return self._accepted

    def _drop(self, reason: DropReason) -> None:
        with self._lock:
            self._drops[reason.value] += 1

    def decode(self, key: str, payload: bytes) -> WireModel | None:
        """The message received on `key`, or None (dropped and counted by reason)."""
        info = self.keys.parse(key)
        if info is None:
            self._drop(DropReason.UNKNOWN_KEY)
            return None
        if len(payload) > MAX_PAYLOAD_BYTES:
            self._drop(DropReason.TOO_LARGE)
            return None
        try:
            raw = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            self._drop(DropReason.NOT_JSON)
            return None
        if not isinstance(raw, dict):
            self._drop(DropReason.NOT_JSON)
            return None
        if raw.get("v") != SCHEMA_VERSION:
            self._drop(DropReason.WRONG_VERSION)
            return None
        if _has_non_finite(raw):
            self._drop(DropReason.NON_FINITE)
            return None
        try:
            message: WireModel = _ADAPTER.validate_python(raw)
        except ValidationError:
            self._drop(DropReason.BAD_SCHEMA)
            return None
        if not isinstance(message, _CHANNEL_TYPES[info.channel]):
            self._drop(DropReason.WRONG_CHANNEL)
            return None
        expected_sender = GROUND_STATION_ID if info.channel in _FROM_GROUND else info.drone_id
        if message.sender != expected_sender or (
            isinstance(message, PlanOffer) and message.drone_id != info.drone_id
        ):
            self._drop(DropReason.SPOOFED_SENDER)
            return None
        with self._lock:
            self._accepted += 1
        return message

    def count(self, reason: DropReason) -> None:
        """Count a drop decided by a consumer (stale sequence number, queue overflow)."""
        self._drop(reason)


# -- target identity -------------------------------------------------------------------------


def make_target_id(detector: int, serial: int) -> str:
    """The id a drone gives the `serial`-th target it finds: 'T<detector:03>-<serial:04>'."""
    return f"T{detector:03d}-{serial % 10_000:04d}"


def canonical_target_id(ids: Iterable[str]) -> str:
    """Of several ids given to one target, the one every node keeps: the smallest.

    Order-independent, so two drones that found one survivor at the same time converge on the
    same id whatever order their alerts arrive in.
    """
    return min(ids)


def nearest_target(
    positions: Mapping[str, tuple[float, float]], x_m: float, y_m: float, radius_m: float
) -> str | None:
    """The id of the known target nearest (x, y) within `radius_m` (horizontal), or None."""
    best: tuple[float, str] | None = None
    for target_id, (tx_m, ty_m) in positions.items():
        d_m = math.hypot(tx_m - x_m, ty_m - y_m)
        if d_m <= radius_m and (best is None or (d_m, target_id) < best):
            best = (d_m, target_id)
    return best[1] if best else None
