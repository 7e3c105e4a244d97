"""Mission protocol (upload, download, clear) for MISSION, FENCE and RALLY items, and the fence.

Pure state machine: `handle_*` methods take the decoded message and return the messages to send.
Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) -> MISSION_ITEM_INT(0) -> ... -> MISSION_ACK.
A stalled upload is re-requested (`tick`) and abandoned after a few tries, as the autopilots do.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(n) -> MISSION_ITEM_INT(n).

The fence: inclusion polygons (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 = vertex count)
and inclusion circles (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, param1 = radius m), in global frames
(x = lat * 1e7, y = lon * 1e7). The vehicle is inside when it is inside every inclusion zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shapely.geometry import Point, Polygon

from swarmcore.geodesy import GeoPoint, LocalTangentPlane
from swarmcore.mavlink import MAVLinkMessage, mavlink2

_M = mavlink2
MISSION_TYPES = (_M.MAV_MISSION_TYPE_MISSION, _M.MAV_MISSION_TYPE_FENCE, _M.MAV_MISSION_TYPE_RALLY)
MAX_ITEMS = 500
UPLOAD_RETRY_S = 1.0
UPLOAD_MAX_RETRIES = 5
_GLOBAL_FRAMES = {
    _M.MAV_FRAME_GLOBAL,
    _M.MAV_FRAME_GLOBAL_INT,
    _M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    _M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    _M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    _M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


@dataclass(frozen=True, slots=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int

    def to_message(self, target_system: int, target_component: int) -> MAVLinkMessage:
        return _M.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, self.mission_type,
        )


@dataclass(slots=True)
class _Upload:
    peer_sysid: int
    peer_compid: int
    mission_type: int
    count: int
    items: list[MissionItem]
    last_activity_s: float
    retries: int = 0


class Fence:
    """Inclusion zones in the vehicle's local ENU frame about its home."""

    def __init__(self, polygons: list[Polygon], circles: list[tuple[float, float, float]]) -> None:
        self.polygons = polygons
        self.circles = circles  # (east_m, north_m, radius_m)

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def contains(self, east_m: float, north_m: float) -> bool:
        point = Point(east_m, north_m)
        for polygon in self.polygons:
            if not polygon.covers(point):
                return False
        return all(math.hypot(east_m - e, north_m - n) <= r for e, n, r in self.circles)


def build_fence(items: list[MissionItem], plane: LocalTangentPlane) -> Fence | str:
    """The fence the items describe, or a one-line reason why they do not describe one."""
    polygons: list[Polygon] = []
    circles: list[tuple[float, float, float]] = []
    i = 0
    while i < len(items):
        item = items[i]
        if item.frame not in _GLOBAL_FRAMES:
            return f"fence item {item.seq}: frame {item.frame} is not a global frame"
        if item.command == _M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION:
            count = int(item.param1)
            group = items[i : i + count]
            if count < 3 or len(group) < count or any(
                g.command != item.command or int(g.param1) != count for g in group
            ):
                return f"fence item {item.seq}: polygon needs {count} >= 3 consistent vertices"
            try:
                vertices = [plane.to_enu(GeoPoint(g.x / 1e7, g.y / 1e7, 0.0))[:2] for g in group]
            except Exception as exc:
                return f"fence item {item.seq}: bad vertex ({exc})"
            polygon = Polygon(vertices)
            if not polygon.is_valid or polygon.area <= 0.0:
                return f"fence item {item.seq}: polygon is not simple"
            polygons.append(polygon)
            i += count
            continue
        if item.command == _M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION:
            if not (math.isfinite(item.param1) and item.param1 > 0.0):
                return f"fence item {item.seq}: circle radius {item.param1} must be > 0"
            try:
                east, north, _ = plane.to_enu(GeoPoint(item.x / 1e7, item.y / 1e7, 0.0))
            except Exception as exc:
                return f"fence item {item.seq}: bad centre ({exc})"
            circles.append((east, north, float(item.param1)))
        # exclusion zones and the return point are stored but not enforced
        i += 1
    return Fence(polygons, circles)


class MissionStore:
    """The vehicle's stored plans, one list per mission type, and the transfer in progress."""

    def __init__(self, system_id: int, component_id: int, plane: LocalTangentPlane) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.plane = plane
        self.items: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        self.fence = Fence([], [])
        self._upload: _Upload | None = None

    def _ack(self, sysid: int, compid: int, result: int, mission_type: int) -> list[MAVLinkMessage]:
        return [_M.MAVLink_mission_ack_message(sysid, compid, result, mission_type)]

    def _request(self, up: _Upload, seq: int) -> list[MAVLinkMessage]:
        return [_M.MAVLink_mission_request_int_message(
            up.peer_sysid, up.peer_compid, seq, up.mission_type)]

    def handle_count(
        self, msg: object, sysid: int, compid: int, now_s: float
    ) -> list[MAVLinkMessage]:
        mission_type = int(getattr(msg, "mission_type", 0))
        count = int(getattr(msg, "count", 0))
        if mission_type not in MISSION_TYPES:
            return self._ack(sysid, compid, _M.MAV_MISSION_UNSUPPORTED, mission_type)
        if count > MAX_ITEMS:
            return self._ack(sysid, compid, _M.MAV_MISSION_NO_SPACE, mission_type)
        if count == 0:
            self._commit(mission_type, [])
            return self._ack(sysid, compid, _M.MAV_MISSION_ACCEPTED, mission_type)
        self._upload = _Upload(sysid, compid, mission_type, count, [], now_s)
        return self._request(self._upload, 0)

    def handle_item(self, msg: object, sysid: int, compid: int, now_s: float,
                    is_int: bool) -> list[MAVLinkMessage]:
        up = self._upload
        mission_type = int(getattr(msg, "mission_type", 0))
        if up is None or mission_type != up.mission_type or sysid != up.peer_sysid:
            return []  # no upload in progress for this peer: ignore, as the autopilots do
        seq = int(getattr(msg, "seq", -1))
        expected = len(up.items)
        if seq != expected:
            return self._request(up, expected)  # ask again for the one we need
        x = getattr(msg, "x", 0)
        y = getattr(msg, "y", 0)
        if not is_int:  # MISSION_ITEM carries degrees as floats
            x, y = round(float(x) * 1e7), round(float(y) * 1e7)
        p1, p2, p3, p4 = (float(getattr(msg, f"param{i}", 0.0)) for i in range(1, 5))
        z = float(getattr(msg, "z", 0.0))
        if any(math.isinf(v) for v in (p1, p2, p3, p4, z)):  # NaN means "unused"; inf is bad
            self._upload = None
            return self._ack(sysid, compid, _M.MAV_MISSION_INVALID, mission_type)
        up.items.append(MissionItem(
            seq, int(getattr(msg, "frame", 0)), int(getattr(msg, "command", 0)),
            int(getattr(msg, "current", 0)), int(getattr(msg, "autocontinue", 0)),
            p1, p2, p3, p4, int(x), int(y), z, mission_type,
        ))
        up.last_activity_s = now_s
        up.retries = 0
        if len(up.items) < up.count:
            return self._request(up, len(up.items))
        self._upload = None
        if mission_type == _M.MAV_MISSION_TYPE_FENCE:
            fence = build_fence(up.items, self.plane)
            if isinstance(fence, str):
                return self._ack(sysid, compid, _M.MAV_MISSION_INVALID_PARAM1, mission_type)
        self._commit(mission_type, up.items)
        return self._ack(sysid, compid, _M.MAV_MISSION_ACCEPTED, mission_type)

    def _commit(self, mission_type: int, items: list[MissionItem]) -> None:
        self.items[mission_type] = list(items)
        if mission_type == _M.MAV_MISSION_TYPE_FENCE:
            fence = build_fence(items, self.plane)
            self.fence = fence if isinstance(fence, Fence) else Fence([], [])

    def handle_request_list(self, msg: object, sysid: int, compid: int) -> list[MAVLinkMessage]:
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type not in MISSION_TYPES:
            return self._ack(sysid, compid, _M.MAV_MISSION_UNSUPPORTED, mission_type)
        return [_M.MAVLink_mission_count_message(
            sysid, compid, len(self.items[mission_type]), mission_type)]

    def handle_request(self, msg: object, sysid: int, compid: int) -> list[MAVLinkMessage]:
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type not in MISSION_TYPES:
            return self._ack(sysid, compid, _M.MAV_MISSION_UNSUPPORTED, mission_type)
        seq = int(getattr(msg, "seq", -1))
        items = self.items[mission_type]
        if not 0 <= seq < len(items):
            return self._ack(sysid, compid, _M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
        return [items[seq].to_message(sysid, compid)]

    def handle_clear(self, msg: object, sysid: int, compid: int) -> list[MAVLinkMessage]:
        mission_type = int(getattr(msg, "mission_type", 0))
        if mission_type == _M.MAV_MISSION_TYPE_ALL:
            for t in MISSION_TYPES:
                self._commit(t, [])
        elif mission_type in MISSION_TYPES:
            self._commit(mission_type, [])
        else:
            return self._ack(sysid, compid, _M.MAV_MISSION_UNSUPPORTED, mission_type)
        return self._ack(sysid, compid, _M.MAV_MISSION_ACCEPTED, mission_type)

    def tick(self, now_s: float) -> list[MAVLinkMessage]:
        """Re-request a stalled upload item; after a few tries give up (OPERATION_CANCELLED)."""
        up = self._upload
        if up is None or now_s - up.last_activity_s < UPLOAD_RETRY_S:
            return []
        if up.retries >= UPLOAD_MAX_RETRIES:
            self._upload = None
            return self._ack(up.peer_sysid, up.peer_compid, _M.MAV_MISSION_OPERATION_CANCELLED,
                             up.mission_type)
        up.retries += 1
        up.last_activity_s = now_s
        return self._request(up, len(up.items))
