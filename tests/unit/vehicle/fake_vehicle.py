"""A tiny scripted autopilot for in-process adapter tests (NOT the stub vehicle).

It speaks just enough MAVLink over a real loopback UDP socket (swarmcore's transport) to exercise
the adapter's wiring: heartbeats, a few telemetry messages, ACKs for commands. Its mode numbers are
written out by hand here so that nothing is shared with the adapter's own tables.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field

from swarmcore.linkspec import parse_link
from swarmcore.mavlink import MAVLinkMessage, MavlinkTransport, mavlink2

PX4 = 12
ARDUPILOT = 3


@dataclass
class Seen:
    """What the fake vehicle received, with wall arrival times."""

    commands: list[MAVLinkMessage] = field(default_factory=list)
    setpoints: list[tuple[float, MAVLinkMessage]] = field(default_factory=list)
    heartbeats: list[MAVLinkMessage] = field(default_factory=list)
    intervals_us: dict[int, float] = field(default_factory=dict)


class FakeVehicle:
    def __init__(self, port: int, *, autopilot: int = PX4, sysid: int = 1, kind: str = "udpout",
                 lat_e7: int = 420000000, lon_e7: int = 120000000, alt_mm: int = 100000) -> None:
        self.link = MavlinkTransport(parse_link(f"{kind}:127.0.0.1:{port}"), system_id=sysid,
                                     component_id=1)
        self.opened = asyncio.Event()
        self.autopilot = autopilot
        self.sysid = sysid
        self.custom_mode = 50593792 if autopilot == PX4 else 5  # hold / LOITER
        self.armed = False
        self.ready = True
        self.paused = False
        self.lat_e7, self.lon_e7, self.alt_mm = lat_e7, lon_e7, alt_mm
        self.results: dict[int, int] = {}  # command id -> MAV_RESULT to answer instead
        self.silent: set[int] = set()  # command ids never answered
        self.seen = Seen()
        self._t0 = time.monotonic()

    def boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000)

    async def run(self) -> None:
        async with self.link, asyncio.TaskGroup() as tg:
            self.opened.set()
            tg.create_task(self._send_loop())
            tg.create_task(self._recv_loop())

    def send(self, msg: MAVLinkMessage) -> None:
        if not self.paused:
            self.link.send(msg)

    async def _send_loop(self) -> None:
        while True:
            healthy = 1 | 2 | 4 | 8 | 32 | 2097152 | 268435456
            health = healthy if self.ready else healthy & ~32 & ~268435456
            self.send(mavlink2.MAVLink_heartbeat_message(
                2, self.autopilot, 1 | (128 if self.armed else 0), self.custom_mode, 4, 3))
            self.send(mavlink2.MAVLink_global_position_int_message(
                self.boot_ms(), self.lat_e7, self.lon_e7, self.alt_mm, 0, 0, 0, 0, 0))
            self.send(mavlink2.MAVLink_sys_status_message(
                healthy, healthy, health, 0, 16000, 100, 90, 0, 0, 0, 0, 0, 0))
            self.send(mavlink2.MAVLink_gps_raw_int_message(
                0, 3 if self.ready else 1, self.lat_e7, self.lon_e7, self.alt_mm, 0, 0, 0, 0, 10))
            self.send(mavlink2.MAVLink_home_position_message(
                self.lat_e7, self.lon_e7, self.alt_mm, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
            await asyncio.sleep(0.1)

    async def _recv_loop(self) -> None:
        async for rx in self.link:
            msg = rx.msg
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.seen.heartbeats.append(msg)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                self.seen.setpoints.append((time.monotonic(), msg))
            elif kind == "COMMAND_LONG":
                self.seen.commands.append(msg)
                self._command(msg)

    def _command(self, msg: MAVLinkMessage) -> None:
        if msg.command in self.silent:
            return
        result = self.results.get(msg.command)
        if result is None:
            result = 0
            if msg.command == 400:  # arm / disarm
                if msg.param1 == 1.0 and not self.ready and msg.param2 != 21196.0:
                    result = 2
                else:
                    self.armed = msg.param1 == 1.0
            elif msg.command == 176:  # DO_SET_MODE
                if self.autopilot == PX4:
                    self.custom_mode = (int(msg.param2) << 16) | (int(msg.param3) << 24)
                else:
                    self.custom_mode = int(msg.param2)
            elif msg.command == 511:
                self.seen.intervals_us[int(msg.param1)] = msg.param2
        self.send(mavlink2.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                       msg.get_srcSystem(),
                                                       msg.get_srcComponent()))
