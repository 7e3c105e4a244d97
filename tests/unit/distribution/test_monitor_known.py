"""The monitor's view of the drones' answers (late joiners): the targets they know, a drone's
last state while none arrived, the start and commands they accepted (pure)."""

from __future__ import annotations

from groundstation.monitor import SwarmView, render
from swarmcore.wire import AlertKind, CommandKind, KnownState, KnownTarget, make_target_id
from tests.support.states import drone_state

NONCE = "0123456789abcdef"
T1 = make_target_id(1, 1)


def target(kind: AlertKind, x_m: float = 30.0, reporter: int = 1) -> KnownTarget:
    return KnownTarget(target_id=T1, kind=kind, x_m=x_m, y_m=8.0, confidence=0.9, detector=1,
                       reporter=reporter)


def test_answers_show_targets_states_and_the_mission_s_start() -> None:
    view = SwarmView()
    view.on_known(KnownState(sender=2, t_s=0.0, nonce=NONCE, targets=[target(AlertKind.CONFIRMED)],
                             state=drone_state(2, 5.0, 6.0), started_unix_s=0.0,
                             command=CommandKind.RETURN), now_s=10.0)
    view.on_known(KnownState(sender=1, t_s=0.0, nonce=NONCE,
                             targets=[target(AlertKind.IDENTIFIED, 30.5)]), now_s=10.0)
    view.on_known(KnownState(sender=3, t_s=0.0, nonce=NONCE,
                             targets=[target(AlertKind.SUSPECTED, 99.0, reporter=3)]), 10.0)
    shown = view.targets[T1]
    assert (shown.status, shown.x_m, shown.reporters) == (AlertKind.IDENTIFIED, 30.5, {1})
    assert view.drones[1].alerts == 2 and view.known_answers == 3  # confirmed, identified
    assert view.drones[2].state is not None and view.drones[2].received_s == 10.0
    text = render(view, 10.5, "paper")
    assert "targets 1" in text.splitlines()[0]
    assert "mission start 00:00:00 UTC  commands accepted: return" in text
    assert any(line.startswith("T001-0001  identified") for line in text.splitlines())


def test_a_live_state_is_not_replaced_by_an_answer_s_older_one() -> None:
    view = SwarmView()
    view.on_state(drone_state(2, 1.0, 1.0), now_s=5.0)
    view.on_known(KnownState(sender=2, t_s=0.0, nonce=NONCE, state=drone_state(2, 9.0, 9.0)),
                  now_s=6.0)
    drone = view.drones[2]
    assert drone.state is not None and drone.state.x_m == 1.0 and drone.received_s == 5.0
