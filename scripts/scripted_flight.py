"""A smoke flight of the stub vehicle alone: a short scripted flight over real MAVLink.

    python scripts/scripted_flight.py --out DIR [--autopilot px4|ardupilot] [--speedup K]

Starts `sim_vehicle_stub` as a separate process on 127.0.0.1, and with raw pymavlink: waits for
the position estimate, arms, climbs (PX4: OFFBOARD climb; ArduPilot: GUIDED takeoff), flies a
10 m square with velocity setpoints streamed at 20 Hz, lands and disarms. The vehicle's truth
log goes to DIR/truth_vehicle1.jsonl. The stub process is stopped on exit, Ctrl-C or failure.
No companion is involved: it checks a stub vehicle with a plain pymavlink client in under a
minute (the mission itself: scripts/mission.sh).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

os.environ.setdefault("MAVLINK20", "1")

import itertools

from pymavlink import mavutil

M = mavutil.mavlink
SETPOINT_RATE_HZ = 20.0
VELOCITY_YAWRATE_MASK = 1479
CLIMB_HEIGHT_M = 5.0
SIDE_M = 10.0
SPEED_M_S = 2.0
PX4_OFFBOARD_MAIN = 6
AP_GUIDED = 4


class FlightError(Exception):
    """A step of the scripted flight failed; the message says which."""


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _speedup(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and 0.5 <= value <= 10.0):
        raise argparse.ArgumentTypeError(f"must be in [0.5, 10], got {text!r}")
    return value


class Flight:
    def __init__(self, conn: Any, speedup: float) -> None:
        self.conn = conn
        self.speedup = speedup
        self.lpn: Any = None

    def wall(self, sim_s: float) -> float:
        return sim_s / self.speedup

    def wait(self, msg_type: str, what: str, sim_timeout_s: float,
             predicate: Any = None) -> Any:
        deadline = time.monotonic() + self.wall(sim_timeout_s) + 2.0
        while (remaining := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(type=msg_type, blocking=True, timeout=remaining)
            if msg is not None and msg.get_srcSystem() == 1 and (
                    predicate is None or predicate(msg)):
                return msg
        raise FlightError(f"timed out waiting for {what}")

    def command(self, command: int, *params: float) -> int:
        p = [*params, *[0.0] * (7 - len(params))]
        for confirmation in range(3):
            self.conn.mav.command_long_send(1, 1, command, confirmation, *p)
            try:
                ack = self.wait("COMMAND_ACK", f"COMMAND_ACK of {command}", 1.0,
                                lambda m: m.command == command)
            except FlightError:
                continue
            return int(ack.result)
        raise FlightError(f"no COMMAND_ACK for command {command} after 3 tries")

    def setpoint(self, vn: float, ve: float, vd: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_YAWRATE_MASK, 0, 0, 0, vn, ve, vd, 0, 0, 0,
            0, 0,
        )

    def stream(self, vn: float, ve: float, vd: float, sim_s: float,
               until: Any = None) -> None:
        """Velocity setpoints at 20 Hz (wall) for sim_s simulated seconds or until `until`."""
        period_s = 1.0 / SETPOINT_RATE_HZ
        end = time.monotonic() + self.wall(sim_s)
        next_send = 0.0
        while (now := time.monotonic()) < end:
            if now >= next_send:
                self.setpoint(vn, ve, vd)
                next_send = now + period_s
            msg = self.conn.recv_match(blocking=True, timeout=max(0.0, next_send - now))
            if msg is not None and msg.get_type() == "LOCAL_POSITION_NED":
                self.lpn = msg
                if until is not None and until(msg):
                    return
        if until is not None:
            raise FlightError("the vehicle did not get where it was sent")


def fly(conn: Any, autopilot: str, speedup: float) -> None:
    f = Flight(conn, speedup)
    gps = M.MAV_SYS_STATUS_SENSOR_GPS
    f.wait("HEARTBEAT", "the vehicle's first HEARTBEAT", 15.0)
    print("vehicle is up; waiting for its position estimate", flush=True)
    f.wait("SYS_STATUS", "the position estimate", 30.0,
           lambda m: m.onboard_control_sensors_health & gps)
    if autopilot == "ardupilot":  # ArduPilot streams little until asked
        f.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000)
        f.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000)
        if f.command(M.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED) != 0:
            raise FlightError("GUIDED refused")
    if f.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != 0:
        raise FlightError("arming refused")
    print("armed", flush=True)
    if autopilot == "px4":
        f.stream(0, 0, 0, sim_s=1.5)  # PX4 wants the stream before OFFBOARD
        if f.command(M.MAV_CMD_DO_SET_MODE, 1, PX4_OFFBOARD_MAIN) != 0:
            raise FlightError("OFFBOARD refused")
        f.stream(0, 0, -2.0, sim_s=10.0, until=lambda m: m.z <= -CLIMB_HEIGHT_M)
    else:
        if f.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, CLIMB_HEIGHT_M) != 0:
            raise FlightError("takeoff refused")
        f.wait("LOCAL_POSITION_NED", "the takeoff height", 15.0,
               lambda m: m.z <= -(CLIMB_HEIGHT_M - 0.3))
    print(f"at {CLIMB_HEIGHT_M:.0f} m; flying a {SIDE_M:.0f} m square at 20 Hz setpoints",
          flush=True)
    leg_s = SIDE_M / SPEED_M_S
    for vn, ve in ((SPEED_M_S, 0.0), (0.0, SPEED_M_S), (-SPEED_M_S, 0.0), (0.0, -SPEED_M_S)):
        f.stream(vn, ve, 0.0, sim_s=leg_s)
    f.stream(0, 0, 0, sim_s=1.5)
    if f.command(M.MAV_CMD_NAV_LAND) != 0:
        raise FlightError("land refused")
    print("landing", flush=True)
    f.wait("EXTENDED_SYS_STATE", "touchdown", 60.0,
           lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
    if f.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) != 0:
        raise FlightError("disarm refused")
    f.wait("HEARTBEAT", "disarmed", 5.0,
           lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    print("landed and disarmed", flush=True)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _summary(truth_path: Path) -> str:
    import json

    records = []
    for line in truth_path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    if not records:
        return "the truth log is empty"
    path_m = sum(
        math.dist((a["north_m"], a["east_m"]), (b["north_m"], b["east_m"]))
        for a, b in itertools.pairwise(records)
    )
    top_m = max(-r["down_m"] for r in records)
    return (f"{len(records)} records, {records[-1]['time_s']:.1f} s simulated, "
            f"{path_m:.1f} m flown, highest {top_m:.1f} m")


def main(argv: list[str] | None = None) -> int:
    parser = _OneLineParser(prog="scripted_flight", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    parser.add_argument("--speedup", type=_speedup, default=2.0)
    args = parser.parse_args(argv)
    out: Path = args.out
    if out.exists() and not out.is_dir():
        print(f"scripted_flight: error: --out {out} exists and is not a directory",
              file=sys.stderr)
        return 2
    print("== SCRIPTED SMOKE FLIGHT: one stub vehicle, flown by a plain pymavlink client over "
          "real MAVLink on 127.0.0.1 (the SAR mission itself: scripts/mission.sh) ==",
          flush=True)
    out.mkdir(parents=True, exist_ok=True)
    truth_path = out / "truth_vehicle1.jsonl"
    stub_log = out / "stub_vehicle1.log"
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                      source_component=190)
    port = conn.port.getsockname()[1]
    with stub_log.open("wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sim_vehicle_stub", "--sysid", "1", "--autopilot",
             args.autopilot, "--link", f"udpout:127.0.0.1:{port}", "--home", "42.0,12.0,0",
             "--speedup", str(args.speedup), "--ready-after-s", "3", "--truth-log",
             str(truth_path)],
            stdout=log, stderr=subprocess.STDOUT,
        )
        status = 0
        try:
            fly(conn, args.autopilot, args.speedup)
        except FlightError as exc:
            print(f"scripted_flight: error: {exc} (stub log: {stub_log})", file=sys.stderr)
            status = 1
        except KeyboardInterrupt:
            print("scripted_flight: interrupted", file=sys.stderr)
            status = 130
        finally:
            _stop(proc)
            conn.close()
    if truth_path.exists():
        print(f"truth log: {truth_path} ({_summary(truth_path)})")
    print(f"stub log:  {stub_log}")
    return status


if __name__ == "__main__":
    sys.exit(main())
