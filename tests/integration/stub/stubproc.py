"""Test helpers: a stub vehicle as a separate process, and a raw pymavlink client (blocking,
used from plain synchronous tests only).

The client listens (udpin) before the stub starts, and the stub sends first (udpout), so there is
no start-up race and no fixed sleep: every wait is for a message, bounded in time.
"""

from __future__ import annotations

import os
import random
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

M = mavutil.mavlink
PX4_OFFBOARD = 6 << 16
PX4_LOITER = (4 << 16) | (3 << 24)
PX4_TAKEOFF = (4 << 16) | (2 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
PX4_RTL = (4 << 16) | (5 << 24)
AP_GUIDED, AP_LOITER, AP_RTL, AP_LAND = 4, 5, 6, 9
STARTUP_WALL_S = 20.0  # a stub process's start plus its readiness delay, on a loaded machine
VELOCITY_YAWRATE_MASK = 1479
POSITION_MASK = 3576


class RawClient:
    """A ground-station-like pymavlink endpoint listening on 127.0.0.1:port."""

    def __init__(self, port: int, source_system: int = 255, signing_key: bytes | None = None,
                 target_system: int = 1, check_inbound: bool = True) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=source_system, source_component=190
        )
        self.target = target_system
        if signing_key is not None:
            accept_all = None if check_inbound else (lambda _mav, _msg_id: True)
            self.conn.setup_signing(signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=accept_all)

    @property
    def mav(self) -> Any:
        return self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def wait(self, msg_type: str | list[str], timeout_s: float = 5.0,
             predicate: Callable[[Any], bool] | None = None) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"no {msg_type} within {timeout_s} s")
            msg = self.conn.recv_match(type=msg_type, blocking=True, timeout=remaining)
            if msg is None:
                continue
            if msg.get_srcSystem() != self.target:
                continue
            if predicate is None or predicate(msg):
                return msg

    def maybe(self, msg_type: str, timeout_s: float,
              predicate: Callable[[Any], bool] | None = None) -> Any | None:
        try:
            return self.wait(msg_type, timeout_s, predicate)
        except AssertionError:
            return None

    def drain(self) -> None:
        """Discard what is queued, so that the next wait sees fresh messages."""
        for _ in range(100_000):
            if self.conn.recv_match(blocking=False) is None:
                return

    def collect(self, wall_s: float) -> list[Any]:
        """Every message from the vehicle during wall_s seconds."""
        out: list[Any] = []
        deadline = time.monotonic() + wall_s
        while (remaining := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=remaining)
            if msg is not None and msg.get_srcSystem() == self.target:
                out.append(msg)
        return out

    def command(self, command: int, *params: float, confirmation: int = 0,
                timeout_s: float = 3.0) -> int:
        """COMMAND_LONG; returns the MAV_RESULT of its COMMAND_ACK."""
        p = [*params, *[0.0] * (7 - len(params))]
        self.mav.command_long_send(self.target, 1, command, confirmation, *p)
        ack = self.wait("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return int(ack.result)

    def command_int(self, command: int, p1: float = 0, p2: float = 0, p3: float = 0,
                    p4: float = 0, x: int = 0, y: int = 0, z: float = 0,
                    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    timeout_s: float = 3.0) -> int:
        self.mav.command_int_send(self.target, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        ack = self.wait("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return int(ack.result)

    def set_mode_px4(self, main: int, sub: int = 0) -> int:
        return self.command(M.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def set_mode_ap(self, mode: int) -> int:
        return self.command(M.MAV_CMD_DO_SET_MODE, 1, mode)

    def velocity(self, vn: float, ve: float, vd: float, yaw_rate: float = 0.0,
                 frame: int = M.MAV_FRAME_LOCAL_NED, mask: int = VELOCITY_YAWRATE_MASK) -> None:
        self.mav.set_position_target_local_ned_send(
            0, self.target, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, yaw_rate
        )

    def position(self, n: float, e: float, d: float) -> None:
        self.mav.set_position_target_local_ned_send(
            0, self.target, 1, M.MAV_FRAME_LOCAL_NED, POSITION_MASK, n, e, d, 0, 0, 0, 0, 0, 0,
            0, 0,
        )

    def stream_velocity(self, vn: float, ve: float, vd: float, wall_s: float,
                        rate_hz: float = 50.0, frame: int = M.MAV_FRAME_LOCAL_NED) -> list[Any]:
        """Send velocity setpoints at about rate_hz (wall) for wall_s; returns what arrived."""
        period = 1.0 / rate_hz
        received: list[Any] = []
        end = time.monotonic() + wall_s
        next_send = time.monotonic()
        while (now := time.monotonic()) < end:
            if now >= next_send:
                self.velocity(vn, ve, vd, frame=frame)
                next_send = now + period
            msg = self.conn.recv_match(blocking=True, timeout=max(0.0, next_send - now))
            if msg is not None and msg.get_srcSystem() == self.target:
                received.append(msg)
        return received

    def first_heartbeat(self, timeout_s: float = STARTUP_WALL_S) -> Any:
        """The stub's first HEARTBEAT (a process start can take seconds on a loaded machine)."""
        return self.wait("HEARTBEAT", timeout_s)

    def wait_ready(self, timeout_s: float = STARTUP_WALL_S) -> None:
        gps = M.MAV_SYS_STATUS_SENSOR_GPS
        self.wait("SYS_STATUS", timeout_s, lambda m: m.onboard_control_sensors_health & gps)

    def wait_mode(self, custom_mode: int, timeout_s: float = 5.0) -> Any:
        return self.wait("HEARTBEAT", timeout_s, lambda m: m.custom_mode == custom_mode)

    def wait_armed(self, armed: bool, timeout_s: float = 5.0) -> Any:
        flag = M.MAV_MODE_FLAG_SAFETY_ARMED
        return self.wait("HEARTBEAT", timeout_s, lambda m: bool(m.base_mode & flag) == armed)

    def local_position(self, timeout_s: float = 3.0,
                       predicate: Callable[[Any], bool] | None = None) -> Any:
        self.drain()
        return self.wait("LOCAL_POSITION_NED", timeout_s, predicate)


def stub_args(port: int, *extra: str, autopilot: str = "px4", speedup: float = 10.0,
              ready_after_s: float = 1.0, home: str = "42.0,12.0,0") -> list[str]:
    return [
        "--autopilot", autopilot, "--link", f"udpout:127.0.0.1:{port}", "--speedup",
        str(speedup), "--ready-after-s", str(ready_after_s), "--home", home, *extra,
    ]


def random_frames(rng: random.Random, good: list[bytes], count: int) -> list[bytes]:
    """Random byte strings and mutated copies of good frames (bit flips, cuts, splices)."""
    frames: list[bytes] = []
    for _ in range(count):
        kind = rng.randrange(5)
        if kind == 0:
            frames.append(rng.randbytes(rng.randrange(1, 300)))
        elif kind == 1:
            frame = bytearray(rng.choice(good))
            for _ in range(rng.randrange(1, 4)):
                frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
            frames.append(bytes(frame))
        elif kind == 2:
            frame = rng.choice(good)
            frames.append(frame[: rng.randrange(1, len(frame))])
        elif kind == 3:
            frames.append(b"\xfd" + rng.randbytes(rng.randrange(0, 280)))
        else:
            a, b = rng.choice(good), rng.choice(good)
            frames.append(a[: rng.randrange(len(a))] + b[rng.randrange(len(b)):])
    return frames
