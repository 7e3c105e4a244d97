"""The monitor's view and its rendering (pure)."""

from __future__ import annotations

from functools import partial

from groundstation.monitor import SwarmView, render
from swarmcore.wire import AlertKind, ControlHolder, DroneStatus, PatrolProgress, Phase
from tests.support.states import drone_state, target_alert

state = partial(drone_state, x_m=1.0, y_m=2.0, battery=0.8)
alert = partial(target_alert, target_id="T001-0001", detector=1)


def rows(text: str) -> dict[str, list[str]]:
    """Drone and target lines by their first cell."""
    return {line.split()[0]: line.split() for line in text.splitlines()[2:] if line.strip()}


def test_drones_with_phase_position_battery_and_link_age() -> None:
    view = SwarmView()
    view.on_liveliness(1, True)
    view.on_state(state(1, x_m=12.34, battery=0.81), now_s=10.0)
    view.on_state(state(2, phase=Phase.INSPECT, target="T001-0001"), now_s=9.0)
    text = render(view, 10.5, "paper")
    assert text.splitlines()[0].startswith("mission paper  drones 2 (ok 2)  targets 0")
    r = rows(text)
    assert r["1"] == [
        "1", "ok", "patrol", "none", "12.3", "2.0", "20.0", "81%", "0.5", "0", "-", "-"
    ]
    assert r["2"] == [
        "2", "ok", "inspect", "none", "1.0", "2.0", "20.0", "80%", "1.5", "0", "-", "T001-0001"
    ]


def test_patrol_progress_and_the_wait_for_a_battery_swap() -> None:
    view = SwarmView()
    resuming = PatrolProgress(tau_s=421.9, end_s=1000.0)
    view.on_state(state(1, phase=Phase.AWAIT_SWAP, patrol=resuming), now_s=1.0)
    view.on_state(state(2, patrol=PatrolProgress(tau_s=1000.0, end_s=1000.0, done=True)), 1.0)
    view.on_state(state(3, patrol=PatrolProgress(tau_s=999.9, end_s=1000.0)), 1.0)
    view.on_state(DroneStatus(sender=4, t_s=0.0, phase=Phase.AWAIT_SWAP, battery_frac=0.3,
                              control=ControlHolder.NONE, reason="on the ground",
                              patrol=PatrolProgress(tau_s=50.0, end_s=200.0)), 1.0)
    text = render(view, 1.5, "paper")
    r = rows(text)
    assert r["1"] == [
        "1", "ok", "await_swap", "none", "1.0", "2.0", "20.0", "80%", "0.5", "0", "42%", "-"
    ]
    assert r["2"][10] == "done"
    assert r["3"][10] == "99%"  # 100 % only once done
    assert r["4"][2:11] == ["await_swap", "none", "-", "-", "-", "30%", "0.5", "0", "25%"]
    # the widest phase keeps the columns aligned: every control cell starts where its header does
    lines = text.splitlines()
    column = lines[1].index("control")
    assert all(line[column - 1] == " " and line[column] != " " for line in lines[2:])


def test_who_flies_each_drone_and_no_ghost_pose() -> None:
    view = SwarmView()
    view.on_state(state(1).model_copy(update={"control": ControlHolder.PILOT}), now_s=1.0)
    view.on_state(state(2).model_copy(update={"control": ControlHolder.COMPANION}), now_s=1.0)
    view.on_state(DroneStatus(sender=2, t_s=0.0, phase=Phase.LINK_LOST, battery_frac=0.5,
                              control=ControlHolder.COMPANION, reason="vehicle link lost"), 2.0)
    r = rows(render(view, 2.5, "paper"))
    assert r["1"][3] == "PILOT"
    assert r["2"][2:8] == ["link_lost", "companion", "-", "-", "-", "50%"]


def test_link_states_stale_gone_wait() -> None:
    view = SwarmView()
    view.on_state(state(1), now_s=0.0)
    view.on_state(state(2), now_s=0.0)
    view.on_liveliness(2, True)
    view.on_liveliness(2, False)
    view.on_liveliness(3, True)  # a token, no state yet
    r = rows(render(view, 5.0, "m", stale_after_s=2.0))
    assert r["1"][1] == "stale" and r["1"][8] == "5.0"
    assert r["2"][1] == "gone"
    assert r["3"][1:3] == ["wait", "-"]
    view.on_state(state(2), now_s=5.0)  # states again: it is back
    assert rows(render(view, 5.1, "m"))["2"][1] == "ok"


def test_targets_keep_their_furthest_status_and_reporters() -> None:
    view = SwarmView()
    view.on_alert(alert(1, AlertKind.SUSPECTED))
    view.on_alert(alert(1, AlertKind.CONFIRMED, x_m=26.0))
    view.on_alert(alert(2, AlertKind.SUSPECTED))  # late and lower: does not undo confirmed
    view.on_alert(alert(3, AlertKind.DISMISSED, target_id="T003-0001", x_m=100.0))
    text = render(view, 0.0, "m")
    r = rows(text)
    assert r["T001-0001"] == ["T001-0001", "confirmed", "26.0", "72.3", "1", "1,2"]
    assert r["T003-0001"][1] == "dismissed"
    assert r["1"][9] == "2" and r["2"][9] == "1"  # alerts each drone sent
    assert "targets 2" in text.splitlines()[0]


def test_identified_overrides_dismissed() -> None:
    view = SwarmView()
    view.on_alert(alert(1, AlertKind.DISMISSED))
    view.on_alert(alert(2, AlertKind.IDENTIFIED))
    assert view.targets["T001-0001"].status is AlertKind.IDENTIFIED


def test_empty_view() -> None:
    assert "(no drone seen yet)" in render(SwarmView(), 0.0, "m")


def test_refused_ground_station_messages_are_listed_by_drone_and_reason() -> None:
    view = SwarmView()
    view.on_state(state(1), now_s=1.0)
    assert "refused" not in render(view, 1.5, "m")
    view.on_state(state(2, refused={"unsigned": 4, "bad_signature": 2}), now_s=1.0)
    text = render(view, 1.5, "m")
    assert "refused ground station messages: drone 2: bad_signature 2, unsigned 4" in text
    assert rows(text)["2"][:3] == ["2", "ok", "patrol"]
