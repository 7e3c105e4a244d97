"""Stub conformance with raw pymavlink: signing, parameters, missions and fences, robustness,
links (tcpin), the truth log under a kill, and the command line."""

from __future__ import annotations

import json
import math
import random
import re
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

from tests.integration.stub.stubproc import (
    AP_GUIDED,
    AP_RTL,
    PX4_LOITER,
    PX4_OFFBOARD,
    M,
    RawClient,
    random_frames,
    stub_args,
)

pytestmark = pytest.mark.integration
KEY_HEX = "42" * 32


def test_signed_vehicle_refuses_unsigned_and_wrongly_signed_clients(stubs, clients,
                                                                    unused_udp_port_factory):
    ports = [unused_udp_port_factory() for _ in range(3)]
    good = clients(ports[0], signing_key=bytes.fromhex(KEY_HEX))
    unsigned = clients(ports[1])
    wrong = clients(ports[2], signing_key=bytes(32), check_inbound=False)
    for port in ports:
        stubs([*stub_args(port, speedup=5.0), "--signing-key", KEY_HEX])
    for client in (good, unsigned, wrong):
        client.wait_ready()
    hb = good.first_heartbeat()
    assert hb.get_signed()  # the vehicle signs what it sends
    assert good.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    for client in (unsigned, wrong):
        client.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert client.maybe("COMMAND_ACK", 1.0) is None
        client.mav.param_request_list_send(1, 1)
        assert client.maybe("PARAM_VALUE", 0.5) is None
        # and the vehicle stayed disarmed
        client.wait_armed(False)


def test_parameter_protocol(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port, speedup=5.0))
    client.first_heartbeat()
    client.mav.param_request_list_send(1, 1)
    # as a ground station does: the count from PARAM_VALUE.param_count, not a fixed number
    # (PX4's list grows with what is modelled: ~30 with the velocity response's gains)
    first = client.wait("PARAM_VALUE")
    values = {first.param_id: first}
    for _ in range(first.param_count - 1):
        pv = client.wait("PARAM_VALUE")
        values[pv.param_id] = pv
    assert len(values) == first.param_count  # each once
    assert {pv.param_count for pv in values.values()} == {first.param_count}
    assert sorted(pv.param_index for pv in values.values()) == list(range(first.param_count))
    assert values["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    # the velocity response's PX4 defaults (docs/stub.md, "Velocity response")
    assert values["MPC_XY_VEL_P_ACC"].param_value == pytest.approx(1.8)
    assert values["MPC_XY_VEL_I_ACC"].param_value == pytest.approx(0.4)
    # PX4 integers travel bit-cast in the float field
    gf = values["GF_ACTION"]
    assert gf.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", gf.param_value))[0] == 2
    client.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32)
    assert client.wait("PARAM_VALUE", predicate=lambda m: m.param_id == "COM_OF_LOSS_T"
                       ).param_value == pytest.approx(2.5)
    bits = struct.unpack("<f", struct.pack("<i", 3))[0]
    client.mav.param_set_send(1, 1, b"GF_ACTION", bits, M.MAV_PARAM_TYPE_INT32)
    pv = client.wait("PARAM_VALUE", predicate=lambda m: m.param_id == "GF_ACTION")
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
    # out of range: refused, the old value is echoed
    client.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 1e6, M.MAV_PARAM_TYPE_REAL32)
    assert client.wait("PARAM_VALUE", predicate=lambda m: m.param_id == "COM_OF_LOSS_T"
                       ).param_value == pytest.approx(2.5)
    client.mav.param_request_read_send(1, 1, b"", values["MIS_TAKEOFF_ALT"].param_index)
    assert client.wait("PARAM_VALUE", predicate=lambda m: m.param_id == "MIS_TAKEOFF_ALT"
                       ).param_value == pytest.approx(2.5)


def _upload(client: RawClient, items: list[tuple], mission_type: int) -> int:
    """Upload (frame, command, p1, lat_deg, lon_deg, alt) items; returns MISSION_ACK.type."""
    client.mav.mission_count_send(1, 1, len(items), mission_type)
    for _ in range(len(items) + 3):
        msg = client.wait(["MISSION_REQUEST_INT", "MISSION_ACK"])
        if msg.get_type() == "MISSION_ACK":
            return int(msg.type)
        frame, command, p1, lat, lon, alt = items[msg.seq]
        client.mav.mission_item_int_send(
            1, 1, msg.seq, frame, command, 0, 1, p1, 0, 0, 0, round(lat * 1e7), round(lon * 1e7),
            alt, mission_type,
        )
    raise AssertionError("upload did not finish")


def _square_fence(lat: float, lon: float, half_m: float) -> list[tuple]:
    dlat = half_m / 111_320.0
    dlon = half_m / (111_320.0 * math.cos(math.radians(lat)))
    corners = [(lat - dlat, lon - dlon), (lat - dlat, lon + dlon), (lat + dlat, lon + dlon),
               (lat + dlat, lon - dlon)]
    vertex = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    return [(M.MAV_FRAME_GLOBAL, vertex, 4, a, b, 0.0) for a, b in corners]


def test_mission_upload_download_and_clear(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stubs(stub_args(unused_udp_port, speedup=5.0))
    client.first_heartbeat()
    waypoints = [(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0,
                  42.0 + i * 1e-4, 12.0, 10.0 + i) for i in range(3)]
    assert _upload(client, waypoints, M.MAV_MISSION_TYPE_MISSION) == M.MAV_MISSION_ACCEPTED
    client.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert client.wait("MISSION_COUNT").count == 3
    for seq, (_, command, _, lat, lon, alt) in enumerate(waypoints):
        client.mav.mission_request_int_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        item = client.wait("MISSION_ITEM_INT", predicate=lambda m, s=seq: m.seq == s)
        assert (item.command, item.x, item.y, item.z) == (command, round(lat * 1e7),
                                                          round(lon * 1e7), alt)
    client.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
    # a bad fence (a 2-vertex polygon) is refused and nothing is stored
    bad = _square_fence(42.0, 12.0, 50.0)[:2]
    bad = [(f, c, 2, a, b, z) for f, c, _, a, b, z in bad]
    assert _upload(client, bad, M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_INVALID_PARAM1
    client.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    assert client.wait("MISSION_COUNT").count == 0
    client.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert client.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    client.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    assert client.wait("MISSION_COUNT").count == 0


def test_px4_fence_breach_holds(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, speedup=5.0), "--offboard-loss-s", "3"])
    client.wait_ready()
    fence = _square_fence(42.0, 12.0, 15.0)
    assert _upload(client, fence, M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_ACCEPTED
    client.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    assert client.wait("MISSION_COUNT").count == 4
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    client.stream_velocity(0, 0, 0, wall_s=0.3)
    assert client.set_mode_px4(6) == 0
    client.stream_velocity(0, 0, -2.0, wall_s=0.3)
    received = client.stream_velocity(5.0, 0, 0, wall_s=1.6)  # 8 s at 5 m/s north: out
    texts = [m.text for m in received if m.get_type() == "STATUSTEXT"]
    assert "Geofence breached: hold" in texts
    modes = [m.custom_mode for m in received if m.get_type() == "HEARTBEAT"]
    assert modes[-1] == PX4_LOITER and PX4_OFFBOARD in modes
    records = stub.truth()
    breach = next(r for r in records if r["fence_breached"])
    assert breach["north_m"] == pytest.approx(15.0, abs=0.6)
    assert records[-1]["north_m"] < 21.0  # braked and held near the boundary, not 40 m on


def test_ardupilot_fence_breach_returns_home(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs([*stub_args(unused_udp_port, autopilot="ardupilot", speedup=10.0),
                  "--param", "FENCE_ENABLE=1", "--param", "RTL_ALT=500"])
    client.wait_ready()
    assert _upload(client, _square_fence(42.0, 12.0, 15.0), M.MAV_MISSION_TYPE_FENCE) == 0
    assert client.set_mode_ap(AP_GUIDED) == 0
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == 0
    assert client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                          100_000) == 0
    client.local_position(timeout_s=3.0, predicate=lambda m: m.z < -3.8)  # takeoff done
    client.position(0.0, 40.0, -4.0)  # east, through the fence
    client.wait("STATUSTEXT", 3.0, lambda m: m.text == "Geofence breached: rtl")
    client.wait_mode(AP_RTL, timeout_s=1.0)
    client.wait_armed(False, timeout_s=10.0)
    final = stub.truth()[-1]
    assert final["landed"] and math.hypot(final["north_m"], final["east_m"]) < 0.6


@pytest.mark.slow
def test_fuzz_random_and_mutated_frames(stubs, clients, unused_udp_port, unused_udp_port_factory):
    """Thousands of bad frames into the vehicle's port; it keeps answering."""
    client = clients(unused_udp_port)
    stub = stubs(stub_args(unused_udp_port, speedup=5.0), truth=False)
    client.wait_ready()
    (vehicle_addr,) = client.conn.clients  # the stub's own socket (udpout sends from it)
    rng = random.Random(1234)
    codec = M.MAVLink(None, 255, 190)
    good = [
        codec.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                                  ).pack(codec),
        codec.command_long_encode(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                                  ).pack(codec),  # for another system
        codec.set_position_target_local_ned_encode(0, 1, 1, 1, 1479, 0, 0, 0, 1, 1, 1, 0, 0, 0,
                                                   0, 0).pack(codec),
        codec.mission_count_encode(1, 1, 3, 0).pack(codec),
        codec.param_set_encode(1, 1, b"COM_OF_LOSS_T", math.nan, 9).pack(codec),
        codec.heartbeat_encode(6, 8, 0, 0, 0, 3).pack(codec),
    ]
    frames = random_frames(rng, good, 4000)
    frames.append(good[1])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", unused_udp_port_factory()))
        for i, frame in enumerate(frames):
            sock.sendto(frame, vehicle_addr)
            if i % 200 == 0:  # keep the link alive and check it answers in between
                client.wait("HEARTBEAT", 2.0)
    finally:
        sock.close()
    assert stub.alive()
    # still answers commands and streams heartbeats; nothing in the fuzz armed it for another id
    client.drain()
    client.wait("HEARTBEAT", 2.0)
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    assert stub.stop() == 0
    lines = stub.output().strip().splitlines()
    summary = next(line for line in lines if "stopped: rx" in line)
    match = re.search(r"(\d+) bad \(crc (\d+), signature \d+, garbage (\d+).* (\d+) for another",
                      summary)
    assert match is not None, summary
    bad, crc, garbage, wrong_target = (int(g) for g in match.groups())
    assert bad > 3000 and crc > 100 and garbage > 100 and wrong_target >= 1, summary
    # counted, but logged at a sane rate: a handful of lines, not thousands
    warnings = [line for line in lines if " WARNING " in line]
    assert len(warnings) < 40, len(warnings)


def test_tcpin_link(stubs, unused_tcp_port):
    """A stub serving TCP (as ArduPilot SITL does) is reached with pymavlink's tcp client."""
    from pymavlink import mavutil

    stubs(["--link", f"tcpin:127.0.0.1:{unused_tcp_port}", "--speedup", "5"], truth=False)
    conn = None
    deadline = time.monotonic() + 10.0
    while conn is None and time.monotonic() < deadline:  # until the server listens
        try:
            conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{unused_tcp_port}",
                                              source_system=255, retries=0)
        except OSError:
            time.sleep(0.05)
    assert conn is not None, "the stub never listened"
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0, 3)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_srcSystem() == 1
    finally:
        conn.close()


def test_truth_log_survives_a_kill(stubs, clients, unused_udp_port):
    client = clients(unused_udp_port)
    stub = stubs(stub_args(unused_udp_port, speedup=10.0))
    client.wait_ready()
    client.collect(0.3)
    stub.proc.send_signal(signal.SIGKILL)
    stub.proc.wait(timeout=5)
    assert stub.truth_path is not None
    lines = stub.truth_path.read_text().splitlines()
    assert len(lines) >= 5
    for line in lines:  # every line is whole: flushed line by line
        record = json.loads(line)
        assert {"time_s", "lat_deg", "lon_deg", "alt_m", "north_m", "east_m", "down_m",
                "vn_m_s", "ve_m_s", "vd_m_s", "yaw_rad", "mode", "armed", "landed",
                "battery_remaining"} <= record.keys()
    times = [json.loads(line)["time_s"] for line in lines]
    assert times == sorted(times)


@pytest.mark.parametrize("argv", [
    ["--sysid", "0"],
    ["--autopilot", "inav"],
    ["--link", "udpout:127.0.0.1"],
    ["--link", "udpin:10.1.2.3:14550"],
    ["--home", "91,0,0"],
    ["--home", "abc"],
    ["--speedup", "-1"],
    ["--signing-key", "xyz"],
    ["--truth-log", "/nonexistent/dir/t.jsonl"],
    ["--param", "NOPE=1"],
    ["--param", "COM_OF_LOSS_T=1e9"],
    ["--guided-timeout-s", "2"],
])
def test_bad_arguments_one_line_exit_2(argv, tmp_path):
    result = subprocess.run([sys.executable, "-m", "sim_vehicle_stub", *argv],
                            capture_output=True, text=True, timeout=20, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sim_vehicle_stub: error:"), result.stderr
    assert list(tmp_path.iterdir()) == []


def test_udpin_link_answers_whoever_spoke(stubs, unused_udp_port):
    """A stub on udpin is silent until a peer speaks, then streams to it."""
    from pymavlink import mavutil

    stubs(["--link", f"udpin:127.0.0.1:{unused_udp_port}", "--speedup", "5"], truth=False)
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{unused_udp_port}", source_system=255)
    try:
        hb = None
        for _ in range(50):  # the stub may not be bound yet: speak again, bounded
            conn.mav.heartbeat_send(6, 8, 0, 0, 0, 3)
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if hb is not None:
                break
        assert hb is not None and hb.get_srcSystem() == 1
        conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                   M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
    finally:
        conn.close()


def test_link_in_use_one_line_exit_1_and_no_truth_log(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        result = subprocess.run(
            [sys.executable, "-m", "sim_vehicle_stub", "--link", f"udpin:127.0.0.1:{port}",
             "--truth-log", str(tmp_path / "truth.jsonl")],
            capture_output=True, text=True, timeout=20,
        )
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot open" in lines[0], result.stderr
    assert list(tmp_path.iterdir()) == []
