"""The vehicle clock follows the vehicle's time_boot_ms, at whatever rate the vehicle runs."""

from __future__ import annotations

import pytest

from companion.vehicle.linkwatch import LinkState, LinkWatch
from companion.vehicle.vclock import VehicleClock


class FakeWall:
    def __init__(self) -> None:
        self.t_s = 1000.0

    def __call__(self) -> float:
        return self.t_s


def test_follows_a_vehicle_running_ten_times_faster() -> None:
    wall = FakeWall()
    clock = VehicleClock(wall)
    assert not clock.synced
    for i in range(30):  # vehicle reports 10x faster than the wall moves, every 0.1 s of wall
        clock.observe_boot_ms(5000 + i * 1000)
        wall.t_s += 0.1
    assert clock.synced
    assert clock.rate == pytest.approx(10.0, rel=1e-6)
    # Between samples it interpolates at that rate: 0.05 s of wall after the last one (+0.1).
    wall.t_s += 0.05
    assert clock.now_s() == pytest.approx(5.0 + 29 + 1.5, rel=1e-6)


def test_monotonic_when_samples_arrive_late_or_the_vehicle_reboots() -> None:
    wall = FakeWall()
    clock = VehicleClock(wall)
    clock.observe_boot_ms(10_000)
    wall.t_s += 0.5
    before = clock.now_s()
    clock.observe_boot_ms(10_100)  # a sample older than the extrapolation
    assert clock.now_s() >= before
    clock.observe_boot_ms(200)  # reboot: time_boot_ms starts again
    assert clock.reboots_seen == 1
    assert clock.now_s() >= before
    wall.t_s += 1.0
    clock.observe_boot_ms(1200)
    assert clock.now_s() >= before + 0.9


def test_a_vehicle_that_boots_later_does_not_freeze_the_clock() -> None:
    wall = FakeWall()
    clock = VehicleClock(wall)
    wall.t_s += 30.0  # the companion waited 30 s for its autopilot
    assert clock.now_s() == pytest.approx(30.0)
    clock.observe_boot_ms(1_000)
    assert clock.now_s() == pytest.approx(30.0)
    wall.t_s += 2.0
    clock.observe_boot_ms(3_000)
    assert clock.now_s() == pytest.approx(32.0)  # moving at the vehicle's pace, no freeze
    # A vehicle far ahead of the free-running clock is simply followed.
    late = VehicleClock(wall)
    late.observe_boot_ms(500_000)
    assert late.now_s() == pytest.approx(500.0)


async def test_sleep_waits_vehicle_time() -> None:
    clock = VehicleClock()
    start = clock.now_s()
    await clock.sleep(0.05)
    assert clock.now_s() - start >= 0.05


def test_link_watch_loses_after_silence_on_both_clocks_and_recovers() -> None:
    watch = LinkWatch(lost_after_s=4.5, min_wall_gap_s=1.5)
    assert watch.update(0.0, 0.0) is LinkState.WAITING
    watch.heartbeat(0.0, 0.0)
    assert watch.update(4.0, 4.0) is LinkState.CONNECTED
    # 10x speed-up: 4.6 vehicle seconds but only 0.46 wall seconds of silence: not yet lost.
    assert watch.update(4.6, 0.46) is LinkState.CONNECTED
    assert watch.update(4.6, 1.6) is LinkState.LOST
    assert watch.losses == 1
    watch.heartbeat(10.0, 10.0)
    assert watch.state is LinkState.CONNECTED and watch.reconnections == 1
