"""The operating commands are sent several times: the mission machine must take repeats alike.
(Checks the companion's mission machine, companion.mission, with the commands as `operate`
builds them.)"""

from __future__ import annotations

from companion.mission import MissionConfig
from groundstation.operate import command_message, start_message
from swarmcore.wire import CommandKind, Phase
from tests.unit.mission.helpers import ALT_M, ON_GROUND, Runner, own, patrolling

CONFIG = MissionConfig(drone_id=1)


def test_repeated_aborts_request_one_landing() -> None:
    runner = patrolling(CONFIG)
    n = len(runner.requests())
    abort = command_message(CommandKind.ABORT, "operator")
    for i in range(5):
        runner.tick(commands=(abort.model_copy(update={"seq": i}),) * 2)
        assert runner.phase is Phase.LAND
    assert runner.requests()[n:] == ["land"]


def test_repeated_returns_keep_returning_and_an_abort_still_lands() -> None:
    runner = patrolling(CONFIG)
    go_home = command_message(CommandKind.RETURN)
    for i in range(5):
        runner.tick(own=own(50.0, 0.0, ALT_M), commands=(go_home.model_copy(update={"seq": i}),))
        assert runner.phase is Phase.RETURN
    reason = runner.state.reason
    runner.tick(own=own(49.0, 0.0, ALT_M), commands=(go_home,))
    assert runner.phase is Phase.RETURN and runner.state.reason == reason
    runner.tick(commands=(command_message(CommandKind.ABORT),))
    assert runner.phase is Phase.LAND


def test_repeated_starts_set_one_start_time() -> None:
    runner = Runner(MissionConfig(drone_id=1, wait_for_start=True))
    ground = {"own": own(0.0, 0.0, 0.0), "vehicle": ON_GROUND}
    start = start_message(1010.0)
    for i, wall in enumerate((1000.0, 1000.2, 1000.4)):
        runner.tick(**ground, wall_unix_s=wall, commands=(start.model_copy(update={"seq": i}),))
        assert runner.phase is Phase.WAIT and runner.state.start_at_unix_s == 1010.0
    runner.tick(**ground, wall_unix_s=1010.0, commands=(start,))
    assert runner.phase is Phase.TAKEOFF
    runner.tick(own=own(0.0, 0.0, 5.0), commands=(start,))  # a late repeat: nothing changes
    assert runner.phase is Phase.TAKEOFF
