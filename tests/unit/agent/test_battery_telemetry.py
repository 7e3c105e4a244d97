"""The battery telemetry the energy monitor needs: current and consumed charge, as the
autopilots send them in SYS_STATUS and BATTERY_STATUS (-1: not measured)."""

from __future__ import annotations

import pytest

from companion.vehicle.telemetry import TelemetryTracker
from swarmcore.geodesy import LocalTangentPlane
from swarmcore.mavlink import MAVLinkMessage, mavlink2
from tests.support.plans import ORIGIN

CELLS_MV = [4000] * 4 + [65535] * 6


def battery_status(
    battery_id: int, current_ca: int, consumed_mah: int, remaining: int
) -> MAVLinkMessage:
    return mavlink2.MAVLink_battery_status_message(
        battery_id, 0, 1, 2500, CELLS_MV, current_ca, consumed_mah, -1, remaining)


def test_current_consumed_and_when_they_came() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    assert t.state(0.0).battery_current_a is None and t.state(0.0).battery_consumed_mah is None
    t.on_sys_status(mavlink2.MAVLink_sys_status_message(0, 0, 0, 0, 15800, 2810, 73, 0, 0, 0, 0,
                                                        0, 0), 2.0)
    s = t.state(2.1)
    assert s.battery_current_a == pytest.approx(28.1) and s.battery_time_s == 2.0
    t.on_battery_status(battery_status(0, 2830, 512, 72), 3.0)
    s = t.state(3.1)
    assert s.battery_consumed_mah == 512.0 and s.battery_current_a == pytest.approx(28.3)
    assert s.battery_remaining_frac == pytest.approx(0.72) and s.battery_time_s == 3.0


def test_unmeasured_fields_and_other_batteries_change_nothing() -> None:
    t = TelemetryTracker(LocalTangentPlane(ORIGIN))
    t.on_battery_status(battery_status(0, 2830, 512, 72), 1.0)
    t.on_battery_status(battery_status(0, -1, -1, 70), 2.0)
    t.on_battery_status(battery_status(1, 100, 9, 10), 3.0)
    s = t.state(3.0)
    assert s.battery_current_a == pytest.approx(28.3) and s.battery_consumed_mah == 512.0
    assert s.battery_remaining_frac == pytest.approx(0.70) and s.battery_time_s == 1.0
