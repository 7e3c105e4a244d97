"""What the live map's page is sent, as JSON-ready dicts, and what it may send back. No I/O.

- `plan_layer(plan)`: the static layer in the mission frame (metres east / north of the plan's
  origin): the area (keep-in), each drone's region, its no-fly zones and its planned lanes (the
  trajectory's knots), and the camera's field of view for the footprints.
- `MapView`: the monitor's `SwarmView` (groundstation.monitor) plus what the map shows and the
  terminal does not: a time-ordered alert log (a drone's repeats of the same alert counted on
  one line), each target's confidence and the spread of the positions its reporters gave (the
  wire carries no covariance: that spread is the uncertainty drawn), each drone's trail.
- `frame(view, ...)`: one push of the live layer; `snapshot(...)`: the same with the trails,
  sent once to a page that (re)connects.
- `parse_command(text)`: an operator's command from the page, validated (`PageCommand`), or the
  reason it is refused (`CommandRefused`), which goes back as an error frame.

Camera footprints: a drone's state carries its position and heading but not its camera's
attitude, so the footprint drawn is the nadir square of side 2 z tan(fov / 2) turned by the
heading (what `figures.py` draws on the patrol); while it inspects or rings a target the real
camera looks sideways at it, which the map does not show.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from groundstation.monitor import SwarmView
from swarmcore.errors import ConfigError
from swarmcore.plan import Plan, PolygonENU
from swarmcore.wire import MAX_DRONE_ID, DroneState, TargetAlert

TRAIL_POINTS = 600  # per drone: at 4 Hz, two and a half minutes of flight
TRAIL_STEP_M = 1.0  # a trail point is added when the drone moved this far from the last one
ALERT_LOG = 200  # alerts kept (and pushed) in the time-ordered list
MAX_COMMAND_BYTES = 2048
START_IN_MAX_S = 3600.0
DEFAULT_HTTP = "127.0.0.1:8080"


def _r(value: float, digits: int = 2) -> float | None:
    return round(value, digits) if math.isfinite(value) else None


def _ring(points: list[tuple[float, float]] | list[Any]) -> list[list[float | None]]:
    return [[_r(float(p[0])), _r(float(p[1]))] for p in points]


def _polygon(poly: PolygonENU) -> dict[str, Any]:
    return {"exterior": _ring(poly.exterior), "holes": [_ring(h) for h in poly.holes]}


def plan_layer(plan: Plan | None, mission: str) -> dict[str, Any]:
    """The map's static layer from the plan (None: only the mission id, the map is fitted to
    the drones as they appear)."""
    if plan is None:
        return {"mission": mission, "area": None, "drones": {}, "fov_deg": 90.0}
    drones: dict[str, Any] = {}
    for sysid, drone in sorted(plan.drones.items()):
        drones[str(sysid)] = {
            "region": [_polygon(p) for p in drone.region],
            "no_fly": [_polygon(p) for p in drone.no_fly],
            "lanes": [[_r(k[1]), _r(k[2])] for k in drone.trajectory.knots],
            "start": [_r(drone.start_m[0]), _r(drone.start_m[1])],
        }
    return {
        "mission": plan.mission_id,
        "area": None if plan.keep_in is None else _polygon(plan.keep_in),
        "drones": drones,
        "fov_deg": plan.parameters.camera_fov_deg,
        "altitude_m": plan.parameters.altitude_m,
    }


def footprint(x_m: float, y_m: float, z_m: float, yaw_rad: float,
              fov_deg: float) -> list[list[float | None]] | None:
    """The nadir camera's ground square under a drone at height z, turned by its heading
    (None on the ground or without a finite pose)."""
    if not all(math.isfinite(v) for v in (x_m, y_m, z_m, yaw_rad)) or z_m < 1.0:
        return None
    half_m = z_m * math.tan(math.radians(fov_deg) / 2.0)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    corners = ((-half_m, -half_m), (half_m, -half_m), (half_m, half_m), (-half_m, half_m))
    return [[_r(x_m + c * dx - s * dy), _r(y_m + s * dx + c * dy)] for dx, dy in corners]


@dataclass
class TargetExtra:
    """What the map keeps of a target beyond the monitor's `TargetView`."""

    confidence: float = 0.0
    ring_radius_m: float | None = None
    reported: dict[int, tuple[float, float]] = field(default_factory=dict)  # by reporter

    def spread_m(self, x_m: float, y_m: float) -> float:
        """How far the reporters' estimates lie from the shown one (0 with one reporter)."""
        return max((math.hypot(px - x_m, py - y_m) for px, py in self.reported.values()),
                   default=0.0)


@dataclass
class MapView(SwarmView):
    """The monitor's view plus the alert log, target details and trails (fed by `watch`)."""

    alert_log: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=ALERT_LOG))
    extras: dict[str, TargetExtra] = field(default_factory=dict)
    trails: dict[int, deque[tuple[float, float]]] = field(default_factory=dict)
    wall: Callable[[], float] = time.time  # the alerts' times, UTC seconds

    def on_alert(self, alert: TargetAlert) -> None:
        super().on_alert(alert)
        extra = self.extras.setdefault(alert.target_id, TargetExtra())
        extra.confidence = max(extra.confidence, alert.confidence)
        if alert.ring_radius_m is not None:
            extra.ring_radius_m = alert.ring_radius_m
        extra.reported[alert.sender] = (alert.x_m, alert.y_m)
        now = round(float(self.wall()), 3)
        last = self.alert_log[-1] if self.alert_log else None
        if last is not None and (last["kind"], last["target"], last["drone"]) == (
                alert.kind.value, alert.target_id, alert.sender):
            # a repeat (CONFIRMED is sent every few seconds while the ring forms): counted
            last.update(count=last["count"] + 1, last_t=now, x=_r(alert.x_m), y=_r(alert.y_m))
            return
        self.alert_log.append({
            "t": now, "last_t": now, "count": 1, "kind": alert.kind.value,
            "target": alert.target_id, "drone": alert.sender, "detector": alert.detector,
            "x": _r(alert.x_m), "y": _r(alert.y_m), "confidence": _r(alert.confidence, 3),
        })

    def record_trails(self) -> None:
        """Add each drone's position to its trail when it moved (called once per frame)."""
        for sysid, drone in self.drones.items():
            s = drone.state
            if s is None or not (math.isfinite(s.x_m) and math.isfinite(s.y_m)):
                continue
            trail = self.trails.setdefault(sysid, deque(maxlen=TRAIL_POINTS))
            if not trail or math.hypot(s.x_m - trail[-1][0], s.y_m - trail[-1][1]) >= TRAIL_STEP_M:
                trail.append((round(s.x_m, 2), round(s.y_m, 2)))


def _drone(view: MapView, sysid: int, now_s: float, stale_after_s: float,
           fov_deg: float) -> dict[str, Any]:
    d = view.drones[sysid]
    out: dict[str, Any] = {
        "id": sysid, "link": d.link(now_s, stale_after_s), "alerts": d.alerts,
        "age_s": None if d.received_s is None else round(now_s - d.received_s, 2),
        "refused": d.refused,
    }
    latest = d.state if d.state is not None else d.status
    if latest is not None:
        out.update(phase=latest.phase.value, control=latest.control.value,
                   target=latest.target_id, battery=latest.battery_frac)
        patrol = latest.patrol
        if patrol is not None and patrol.end_s > 0.0:
            out["patrol"] = 1.0 if patrol.done else round(
                min(0.99, max(0.0, patrol.tau_s / patrol.end_s)), 3)
    s = d.state
    if isinstance(s, DroneState):
        out.update(x=_r(s.x_m), y=_r(s.y_m), z=_r(s.z_m), yaw=_r(s.yaw_rad, 3),
                   speed=_r(math.hypot(s.vx_m_s, s.vy_m_s)),
                   footprint=footprint(s.x_m, s.y_m, s.z_m, s.yaw_rad, fov_deg))
    return out


def frame(view: MapView, now_s: float, *, stale_after_s: float, fov_deg: float,
          seq: int, trails: bool = False) -> dict[str, Any]:
    """One push of the live layer (`trails`: each drone's whole trail too, for a new page)."""
    targets = []
    for target_id in sorted(view.targets):
        t = view.targets[target_id]
        extra = view.extras.get(target_id, TargetExtra())
        targets.append({
            "id": target_id, "status": t.status.value, "x": _r(t.x_m), "y": _r(t.y_m),
            "detector": t.detector, "reporters": sorted(t.reporters),
            "confidence": _r(extra.confidence, 3), "ring_radius_m": extra.ring_radius_m,
            "spread_m": _r(extra.spread_m(t.x_m, t.y_m)),
        })
    out: dict[str, Any] = {
        "type": "snapshot" if trails else "frame", "seq": seq,
        "t": round(float(view.wall()), 3),
        "drones": [_drone(view, s, now_s, stale_after_s, fov_deg) for s in sorted(view.drones)],
        "targets": targets,
        "alerts": list(view.alert_log),
    }
    if trails:
        out["trails"] = {str(s): [list(p) for p in trail] for s, trail in view.trails.items()}
    return out


# ---------------------------------------------------------------------- settings
def parse_http(text: str) -> tuple[str, int]:
    """`HOST:PORT` (port 0: any free one) for the HTTP server."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise ConfigError(f"--http {text!r}: expected HOST:PORT, e.g. {DEFAULT_HTTP}")
    return host.strip("[]"), int(port)


def parse_bounds(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) for v in values) or not (
        values[0] < values[2] and values[1] < values[3]
    ):
        raise ConfigError(f"--background-bounds {text!r}: W,S,E,N in mission metres, W<E, S<N")
    return values


@dataclass(frozen=True)
class Background:
    source: str  # a file path or an http(s) URL
    bounds: list[float]  # west, south, east, north in mission-frame metres

    @property
    def is_url(self) -> bool:
        return self.source.startswith(("http://", "https://"))

    def layer(self) -> dict[str, Any]:
        return {"url": self.source if self.is_url else "/background", "bounds": self.bounds}


# ---------------------------------------------------------------------- from the page
CommandName = Literal["start", "abort", "return", "resume"]


class PageCommand(BaseModel):
    """An operator's command as the page sends it over the websocket."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True)

    type: Literal["command"]
    kind: CommandName
    drone: int | None = Field(default=None, ge=1, le=MAX_DRONE_ID,
                              description="one drone (its own key); None: every drone")
    in_s: float = Field(default=0.0, ge=0.0, le=START_IN_MAX_S,
                        description="start: seconds from now")
    id: int | None = Field(default=None, ge=0, lt=2**53, description="echoed in the reply")


@dataclass(frozen=True)
class CommandRefused:
    """Why a page's message was not sent to the drones (the error frame's text)."""

    reason: str
    id: int | None = None

    def frame(self) -> dict[str, Any]:
        return {"type": "error", "error": self.reason, "id": self.id}


def parse_command(text: str | bytes, drones: frozenset[int] | None) -> PageCommand | CommandRefused:
    """The page's message as a command, or why not (never raises). `drones`: the plan's
    drones (a command for another is refused); None when the plan is not known."""
    if len(text) > MAX_COMMAND_BYTES:
        return CommandRefused(f"message too large ({len(text)} bytes)")
    try:
        data = json.loads(text)
    except (ValueError, UnicodeDecodeError):
        return CommandRefused("not JSON")
    if not isinstance(data, dict):
        return CommandRefused("not a JSON object")
    ident = data.get("id") if isinstance(data.get("id"), int) else None
    if data.get("type") != "command":
        return CommandRefused(f"unknown message type {str(data.get('type'))[:40]!r}", ident)
    try:
        command = PageCommand.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        return CommandRefused(f"bad command: {where}: {first['msg']}", ident)
    if command.drone is not None and drones is not None and command.drone not in drones:
        return CommandRefused(f"drone {command.drone} is not in the plan", ident)
    if command.kind == "start" and command.drone is not None:
        return CommandRefused("start goes to every drone", ident)
    return command
