"""The live map's pure parts: the plan's layer, the frames, the page's commands, the settings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from groundstation.web.command import add_parser
from groundstation.web.mapdata import (
    MAX_COMMAND_BYTES,
    CommandRefused,
    MapView,
    PageCommand,
    footprint,
    frame,
    parse_bounds,
    parse_command,
    parse_http,
    plan_layer,
)
from swarmcore.errors import ConfigError
from swarmcore.wire import AlertKind, ControlHolder, DroneStatus, Phase
from tests.support.plans import make_plan
from tests.support.states import drone_state, target_alert

DRONES = frozenset({1, 2, 3})


def _frame(view: MapView, now_s: float = 10.0, **kw: object) -> dict[str, object]:
    return frame(view, now_s, stale_after_s=2.0, fov_deg=90.0, seq=1, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("text", [
    "", "nope", "[]", "3", json.dumps({"type": "hello"}), json.dumps({"kind": "abort"}),
    json.dumps({"type": "command", "kind": "selfdestruct"}),
    json.dumps({"type": "command", "kind": "abort", "drone": 0}),
    json.dumps({"type": "command", "kind": "abort", "drone": 4}),  # not in the plan
    json.dumps({"type": "command", "kind": "abort", "drone": "1"}),
    json.dumps({"type": "command", "kind": "abort", "sudo": True}),
    json.dumps({"type": "command", "kind": "start", "in_s": 1e9}),
    json.dumps({"type": "command", "kind": "start", "drone": 2}),
    '{"type": "command", "kind": "start", "in_s": NaN}',
    json.dumps({"type": "command", "kind": "abort", "reason": "x" * MAX_COMMAND_BYTES}),
    b"\xff\xfe",
])
def test_a_malformed_or_unknown_command_is_refused_with_a_reason(text: str | bytes) -> None:
    refused = parse_command(text, DRONES)
    assert isinstance(refused, CommandRefused) and refused.reason
    assert refused.frame()["type"] == "error"


def test_a_refusal_echoes_the_pages_id() -> None:
    refused = parse_command(json.dumps({"type": "command", "kind": "fly", "id": 12}), DRONES)
    assert isinstance(refused, CommandRefused) and refused.frame()["id"] == 12


@pytest.mark.parametrize(("text", "kind", "drone"), [
    ('{"type": "command", "kind": "abort"}', "abort", None),
    ('{"type": "command", "kind": "return", "drone": 2, "id": 3}', "return", 2),
    ('{"type": "command", "kind": "resume", "drone": 3}', "resume", 3),
    ('{"type": "command", "kind": "start", "in_s": 30}', "start", None),
])
def test_the_four_commands_parse(text: str, kind: str, drone: int | None) -> None:
    command = parse_command(text, DRONES)
    assert isinstance(command, PageCommand)
    assert (command.kind, command.drone) == (kind, drone)


def test_without_a_plan_any_drone_id_is_accepted() -> None:
    assert isinstance(parse_command('{"type":"command","kind":"abort","drone":40}', None),
                      PageCommand)


def test_the_server_listens_on_loopback_unless_told() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    args = parser.parse_args(["web", "--mission", "m"])
    assert parse_http(args.http) == ("127.0.0.1", 8080)
    assert parse_http("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_http("[::1]:0") == ("::1", 0)
    for bad in ("8080", "host:", "h:99999", ":80"):
        with pytest.raises(ConfigError):
            parse_http(bad)


def test_background_bounds() -> None:
    assert parse_bounds("-10,-20,600,120") == [-10.0, -20.0, 600.0, 120.0]
    for bad in ("1,2,3", "5,0,1,10", "a,b,c,d", "0,0,nan,1"):
        with pytest.raises(ConfigError):
            parse_bounds(bad)


def test_the_plans_layer_has_regions_lanes_and_the_camera(tmp_path: Path) -> None:
    plan = make_plan(tmp_path, drones=2)
    layer = plan_layer(plan, plan.mission_id)
    assert layer["mission"] == plan.mission_id
    assert set(layer["drones"]) == {str(s) for s in plan.drones}
    for sysid, drone in plan.drones.items():
        entry = layer["drones"][str(sysid)]
        assert len(entry["lanes"]) == len(drone.trajectory.knots)
        assert len(entry["region"]) == len(drone.region)
    assert layer["fov_deg"] == plan.parameters.camera_fov_deg
    json.dumps(layer)  # JSON as it is
    assert plan_layer(None, "m")["drones"] == {}


def test_the_footprint_is_the_nadir_square_turned_by_the_heading() -> None:
    corners = footprint(10.0, 20.0, 20.0, math.pi / 4, 90.0)
    assert corners is not None
    sides = [math.dist(corners[i], corners[(i + 1) % 4]) for i in range(4)]  # type: ignore[arg-type]
    assert all(abs(s - 40.0) < 0.05 for s in sides)  # 2 z tan(45 deg)
    assert abs(corners[0][0] - 10.0) < 0.05  # type: ignore[operator]  # turned 45 deg
    assert footprint(0.0, 0.0, 0.2, 0.0, 90.0) is None  # on the ground


def test_a_frame_shows_state_control_link_and_age() -> None:
    view = MapView()
    view.on_state(drone_state(1, 3.0, 4.0, control=ControlHolder.PILOT), now_s=9.0)
    view.on_state(DroneStatus(sender=2, t_s=0.0, phase=Phase.LINK_LOST, reason="link"),
                  now_s=5.0)
    out = _frame(view)
    [one, two] = out["drones"]  # type: ignore[misc]
    assert one["control"] == "pilot" and one["link"] == "ok" and one["age_s"] == 1.0
    assert one["x"] == 3.0 and one["footprint"] is not None
    assert two["phase"] == "link_lost" and two["link"] == "stale" and "x" not in two
    json.dumps(out)


def test_alerts_are_time_ordered_repeats_counted_and_the_target_keeps_its_furthest_status(
) -> None:
    clock = iter(range(100, 200))
    view = MapView(wall=lambda: float(next(clock)))
    view.on_alert(target_alert(1, AlertKind.SUSPECTED, "T001-0001", 26.0, 71.0))
    for _ in range(3):
        view.on_alert(target_alert(1, AlertKind.CONFIRMED, "T001-0001", 26.4, 72.3))
    view.on_alert(target_alert(2, AlertKind.IDENTIFIED, "T001-0001", 27.4, 72.3,
                               detector=1))
    view.on_alert(target_alert(1, AlertKind.SUSPECTED, "T001-0001", 26.0, 71.0))  # late
    out = _frame(view)
    alerts = out["alerts"]
    assert [a["kind"] for a in alerts] == ["suspected", "confirmed", "identified", "suspected"]  # type: ignore[union-attr]
    assert alerts[1]["count"] == 3 and alerts[1]["last_t"] > alerts[1]["t"]  # type: ignore[index]
    assert [a["t"] for a in alerts] == sorted(a["t"] for a in alerts)  # type: ignore[union-attr]
    [target] = out["targets"]  # type: ignore[misc]
    assert target["status"] == "identified" and target["detector"] == 1
    assert target["reporters"] == [1, 2]
    assert target["spread_m"] == pytest.approx(math.hypot(1.4, 1.3), abs=0.02)


def test_trails_grow_when_the_drone_moves_and_go_to_new_pages_only() -> None:
    view = MapView()
    for i in range(5):
        view.on_state(drone_state(1, 2.0 * i, 0.0), now_s=float(i))
        view.record_trails()
        view.record_trails()  # not moved: no new point
    assert list(view.trails[1]) == [(2.0 * i, 0.0) for i in range(5)]
    assert "trails" not in _frame(view)
    assert _frame(view, trails=True)["trails"] == {"1": [[2.0 * i, 0.0] for i in range(5)]}
