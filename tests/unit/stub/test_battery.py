"""The stub's battery (sim_vehicle_stub.battery and the vehicle core in simulated time): the
default quad's endurance, the voltage, telemetry units, the ArduPilot reset and PX4's refill."""

from __future__ import annotations

import pytest

from sim_vehicle_stub.battery import BatteryModel, BatteryPack, FlightLoad, cell_open_circuit_v
from sim_vehicle_stub.vehicle import StubConfig, VehicleCore
from swarmcore.geodesy import GeoPoint
from swarmcore.mavlink import mavlink2
from tests.unit.stub.gcs import command

M = mavlink2
BATTERY_RESET = 42651
HOVER = FlightLoad(armed=True, on_ground=False)




def run(c: VehicleCore, start_s: float, end_s: float, dt_s: float = 0.1) -> float:
    t = start_s
    while t < end_s - 1e-9:
        t += dt_s
        c.step(t)
    return t


def test_default_quad_hovers_about_7_minutes_like_arducopter_sitl():
    """ArduCopter SITL's default copter: 3300 mAh, ~28 A: 10 % every 40 s, about 7 min."""
    model = BatteryModel()
    pack = BatteryPack(3300.0)
    amps = model.current_a(HOVER)
    t_s = 0.0
    while pack.remaining_fraction() > 0.9:
        pack.drain(amps, 1.0)
        t_s += 1.0
    assert t_s == pytest.approx(40.0, rel=0.15)
    while pack.remaining_fraction() > 0.0:
        pack.drain(amps, 1.0)
        t_s += 1.0
    assert t_s / 60.0 == pytest.approx(7.0, rel=0.15)
    cruise = model.current_a(FlightLoad(armed=True, on_ground=False, speed_xy_m_s=5.0))
    assert 3300.0 / cruise * 3.6 / 60.0 == pytest.approx(7.0, rel=0.15)


def test_current_follows_the_flight_state():
    model = BatteryModel()
    disarmed = model.current_a(FlightLoad(armed=False, on_ground=True))
    ground = model.current_a(FlightLoad(armed=True, on_ground=True))
    hover = model.current_a(HOVER)
    climb = model.current_a(FlightLoad(armed=True, on_ground=False, climb_m_s=2.0))
    descend = model.current_a(FlightLoad(armed=True, on_ground=False, climb_m_s=-1.0))
    cruise = model.current_a(FlightLoad(armed=True, on_ground=False, speed_xy_m_s=5.0))
    assert disarmed <= ground < descend < hover < cruise < climb
    with pytest.raises(ValueError, match="hover_a"):
        BatteryModel(hover_a=float("nan"))


def test_voltage_of_a_4s_pack_sags_under_load_and_with_the_charge():
    model = BatteryModel()
    pack = BatteryPack(3300.0)
    assert pack.voltage_v(model, 0.0) == pytest.approx(16.8)
    loaded = pack.voltage_v(model, 28.0)
    assert loaded == pytest.approx(16.8 - 28.0 * model.internal_resistance_ohm)
    pack.reset(20.0)
    assert pack.remaining_fraction() == pytest.approx(0.2)
    assert pack.voltage_v(model, 0.0) == pytest.approx(4 * cell_open_circuit_v(0.2))
    assert pack.voltage_v(model, 0.0) < loaded
    assert BatteryPack(0.0).remaining_fraction() == 1.0  # no capacity: unlimited


def _airborne(autopilot: str, **params: float) -> tuple[VehicleCore, float]:
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), autopilot=autopilot,
                               ready_after_s=0.0, params=params), now_s=0.0)
    if autopilot == "px4":
        assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, 10.0) == 0
    else:
        assert command(c, 0.0, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert command(c, 0.0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(c, 0.0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == 0
    return c, run(c, 0.0, 20.0)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_telemetry_reports_the_model_in_mavlink_units(autopilot):
    c, t = _airborne(autopilot)
    v = c.vehicle
    sys_status = c.message("SYS_STATUS", t)
    battery = c.message("BATTERY_STATUS", t)
    assert sys_status.current_battery == pytest.approx(v.battery_current_a() * 100, abs=1)  # cA
    assert 27.0 < sys_status.current_battery / 100 < 30.0
    assert sys_status.voltage_battery == pytest.approx(v.battery_voltage_v() * 1000, abs=1)  # mV
    assert battery.current_battery == sys_status.current_battery
    assert battery.current_consumed == int(v.consumed_mah)  # mAh
    assert battery.current_consumed == pytest.approx(28.5 * 20 / 3.6, rel=0.1)  # 20 s flown
    assert sum(battery.voltages[:4]) == pytest.approx(sys_status.voltage_battery, abs=4)


@pytest.mark.parametrize(("autopilot", "sys_status_pct", "battery_status_pct"),
                         [("ardupilot", 95, 95), ("px4", 96, 96)])
def test_remaining_percent_rounded_as_each_autopilot_does(
    autopilot, sys_status_pct, battery_status_pct
):
    """ArduPilot truncates (a uint8 of 100 x remaining / capacity), PX4 rounds SYS_STATUS up
    (ceilf) and BATTERY_STATUS to the nearest (roundf); measured on ArduCopter SITL: the reported
    % is 0 to 1.04 below the true one."""
    c, t = _airborne(autopilot)
    c.vehicle.battery.consumed_mah = 0.0451 * c.vehicle.battery_capacity_mah()  # 95.49 % left
    assert c.message("SYS_STATUS", t).battery_remaining == sys_status_pct
    c.vehicle.battery.consumed_mah = 0.0449 * c.vehicle.battery_capacity_mah()  # 95.51 % left
    assert c.message("BATTERY_STATUS", t).battery_remaining == battery_status_pct


def test_ardupilot_battery_reset_when_disarmed_and_when_armed():
    """GCS_MAVLINK::handle_command_battery_reset -> AP_BattMonitor::reset_remaining_mask:
    consumed = (100 - param2) % of BATT_CAPACITY for the monitors in the mask, ACCEPTED armed or
    not (measured on ArduCopter SITL 4.6.2: ACCEPTED at 100 % disarmed, at 50 % armed)."""
    c = VehicleCore(StubConfig(home=GeoPoint(42.0, 12.0, 0.0), autopilot="ardupilot",
                               ready_after_s=0.0, params={"BATT_CAPACITY": 1000.0}), now_s=0.0)
    v = c.vehicle
    v.battery.reset(10.0)
    # below BATT_LOW_MAH: AP_BattMonitor_Backend::arming_checks refuses to arm
    assert command(c, 0.1, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, 0.2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert command(c, 0.3, BATTERY_RESET, 0b10, 100.0) == 0  # not our monitor: no change
    assert v.battery_remaining() == pytest.approx(0.1)
    assert command(c, 0.4, BATTERY_RESET, 1, 100.0) == 0
    assert v.battery_remaining() == 1.0 and v.consumed_mah == 0.0
    assert command(c, 0.5, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command(c, 0.6, BATTERY_RESET, 1, 50.0) == 0  # armed: accepted too
    assert v.consumed_mah == pytest.approx(500.0)
    assert command(c, 0.7, BATTERY_RESET, 1, 150.0) == 0  # clipped to 100 %
    assert v.consumed_mah == 0.0


def test_ardupilot_low_battery_failsafe_then_a_swap_clears_it():
    c, t = _airborne("ardupilot", BATT_CAPACITY=200.0, BATT_LOW_MAH=60.0)
    t = run(c, t, t + 60.0)  # 200 mAh at 28 A: about 26 s; the failsafe at 140 mAh used
    v = c.vehicle
    assert v.low_battery_latched and v.mode.name in ("RTL", "LAND")
    t = run(c, t, t + 60.0)
    assert not v.armed and v.state.landed
    assert command(c, t, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert command(c, t, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert command(c, t, BATTERY_RESET, 1, 100.0) == 0
    assert not v.low_battery_latched
    assert command(c, t, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0


def test_px4_has_no_battery_reset_and_refills_when_disarmed():
    """PX4 has no MAV_CMD_BATTERY_RESET (Commander answers an unknown command UNSUPPORTED); its
    SITL battery simulator (battery_simulator/BatterySimulator.cpp) is full while disarmed."""
    c, t = _airborne("px4", BAT1_CAPACITY=1000.0)
    v = c.vehicle
    assert v.battery_remaining() < 0.9
    assert command(c, t, BATTERY_RESET, 1, 100.0) == M.MAV_RESULT_UNSUPPORTED
    assert v.battery_remaining() < 0.9
    assert command(c, t, M.MAV_CMD_NAV_LAND) == 0
    t = run(c, t, t + 40.0)
    assert not v.armed
    assert v.battery_remaining() == 1.0
