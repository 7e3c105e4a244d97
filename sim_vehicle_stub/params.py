"""The parameter protocol: the store (typed values, ranges, the wire encoding of integers) and
the answers to PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET.

PX4 puts integer parameters bit for bit into PARAM_VALUE's float field (MAVLink's
"bytewise" encoding); ArduPilot converts them to float (C cast). Both are modelled. A refused
PARAM_SET is answered with the value in force; an unknown name gets no answer, as on both.
"""

from __future__ import annotations

import math
import struct

from sim_vehicle_stub.personality import ParamSpec, ParamType
from swarmcore.mavlink import MAVLinkMessage, mavlink2


def _param_id(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00").strip()


class ParamStore:
    """Name -> value for the modelled parameters, in a fixed order (the index)."""

    def __init__(self, specs: tuple[ParamSpec, ...], bytewise: bool) -> None:
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values: dict[str, float] = {s.name: float(s.default) for s in specs}
        self.bytewise = bytewise

    def __len__(self) -> int:
        return len(self._order)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._order)

    def index_of(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def lookup(self, raw_id: str | bytes, index: int) -> str | None:
        """PARAM_REQUEST_READ's addressing: by index when index >= 0, else by name."""
        if index >= 0:
            return self.name_at(index)
        name = _param_id(raw_id)
        return name if name in self._values else None

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def set(self, name: str, value: float) -> bool:
        """Set a decoded value; False (and nothing changes) if non-finite or out of range."""
        spec = self._specs[name]
        if not math.isfinite(value) or not spec.min_value <= value <= spec.max_value:
            return False
        self._values[name] = float(round(value)) if spec.ptype == ParamType.INT32 else value
        return True

    def set_initial(self, name: str, value: float) -> None:
        """Set from the command line; ValueError names the range when out of it."""
        if not self.set(name, value):
            spec = self._specs[name]
            raise ValueError(
                f"{name}={value} is outside [{spec.min_value}, {spec.max_value}]"
            )

    def encode(self, name: str) -> float:
        """The float that goes into PARAM_VALUE.param_value."""
        spec = self._specs[name]
        value = self._values[name]
        if spec.ptype == ParamType.INT32 and self.bytewise:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return value

    def decode(self, name: str, wire_value: float, wire_type: int) -> float:
        """The value a PARAM_SET means, given its param_type."""
        spec = self._specs[name]
        if spec.ptype == ParamType.INT32 and self.bytewise and wire_type == ParamType.INT32:
            try:
                return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
            except (OverflowError, struct.error):
                return math.nan
        return wire_value


def param_value(store: ParamStore, name: str) -> MAVLinkMessage:
    """PARAM_VALUE for one parameter (its index and the count included)."""
    spec = store.spec(name)
    return mavlink2.MAVLink_param_value_message(
        name.encode("ascii"), store.encode(name), int(spec.ptype), len(store),
        store.index_of(name),
    )


def answer_request_list(store: ParamStore) -> list[MAVLinkMessage]:
    return [param_value(store, name) for name in store.names()]


def answer_request_read(store: ParamStore, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
    name = store.lookup(msg.param_id, int(msg.param_index))
    return [param_value(store, name)] if name is not None else []


def apply_param_set(store: ParamStore, msg: MAVLinkMessage,
                    read_only: frozenset[str] = frozenset()) -> tuple[list[MAVLinkMessage], bool]:
    """PARAM_SET: (the answer, whether a value changed). Unknown name: no answer."""
    name = store.lookup(msg.param_id, -1)
    if name is None:
        return [], False
    changed = False
    if name not in read_only:
        value = store.decode(name, float(msg.param_value), int(msg.param_type))
        changed = store.set(name, value)
    return [param_value(store, name)], changed  # the value now in force (old one if refused)
