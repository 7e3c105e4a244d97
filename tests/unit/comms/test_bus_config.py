"""Bus configuration (loopback-only defaults, files, zenoh's own checks) and the queues."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from companion.mission import MissionConfig
from swarmcore.bus import BusConfig, QueueMode, _bridge, _Inbox
from swarmcore.errors import ConfigError
from swarmcore.plan import MissionParameters


def test_defaults_never_leave_the_machine() -> None:
    config = BusConfig()
    assert config.mode == "peer"
    assert config.multicast_scouting is False
    assert config.listen == ["tcp/127.0.0.1:0"] and config.connect == []
    zenoh_config = json.loads(config.to_zenoh().get_json("scouting/multicast/enabled"))
    assert zenoh_config is False
    assert json.loads(config.to_zenoh().get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


def test_field_config_from_file(tmp_path: Path) -> None:
    path = tmp_path / "field.yaml"
    path.write_text(
        "bus:\n"
        "  mode: peer\n"
        "  listen: [tcp/0.0.0.0:7447]\n"
        "  connect: [tcp/192.168.10.1:7447]\n"
        "  multicast_scouting: true\n"
        "  multicast_interface: wlan0\n"
        "  lease_ms: 3000\n"
    )
    config = BusConfig.from_file(path)
    assert config.multicast_scouting and config.multicast_interface == "wlan0"
    zc = config.to_zenoh()
    assert json.loads(zc.get_json("connect/endpoints")) == ["tcp/192.168.10.1:7447"]
    assert json.loads(zc.get_json("transport/link/tx/lease")) == 3000
    assert json.loads(zc.get_json("scouting/multicast/interface")) == "wlan0"


@pytest.mark.parametrize(
    "data",
    [{"mode": "satellite"}, {"listen": ["127.0.0.1:7447"]}, {"lease_ms": 0}, {"colour": "red"}],
)
def test_bad_config_is_a_config_error(data: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="bus configuration"):
        BusConfig.from_dict(data)


def test_zenoh_rejects_unknown_extra_settings() -> None:
    with pytest.raises(ConfigError, match="zenoh rejects"):
        BusConfig(extra={"no/such/setting": 1}).to_zenoh()


def test_unreadable_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        BusConfig.from_file(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ConfigError):
        BusConfig.from_file(tmp_path / "list.yaml")


async def test_latest_queue_keeps_one_value_per_key_fifo_drops_when_full() -> None:
    latest: _Inbox[str] = _Inbox(QueueMode.LATEST, maxsize=2)
    for key, value in [("a", "a1"), ("b", "b1"), ("a", "a2")]:
        latest.push(key, value)
    assert [latest.get_nowait(), latest.get_nowait(), latest.get_nowait()] == ["b1", "a2", None]
    for key in ("x", "y", "z"):  # more keys than slots: the oldest key goes, counted
        latest.push(key, key)
    assert latest.dropped == 1 and latest.get_nowait() == "y"

    fifo: _Inbox[int] = _Inbox(QueueMode.FIFO, maxsize=3)
    for i in range(5):
        fifo.push("k", i)
    assert fifo.dropped == 2
    assert [await fifo.get(), await fifo.get(), await fifo.get()] == [0, 1, 2]
    fifo.close()
    assert await fifo.get() is None


class _FakeSample:
    key_expr = "sar/m/drone/1/state"


def test_callback_after_the_loop_closed_does_nothing() -> None:
    loop = asyncio.new_event_loop()
    inbox: _Inbox[str] = _Inbox(QueueMode.FIFO, 4)
    callback = _bridge(loop, inbox, lambda sample: "item")
    loop.close()
    callback(_FakeSample())  # type: ignore[arg-type]  # must not raise on a closed loop
    assert inbox.received == 0


async def test_callback_hands_over_on_the_loop_and_skips_what_decode_drops() -> None:
    loop = asyncio.get_running_loop()
    inbox: _Inbox[str] = _Inbox(QueueMode.FIFO, 4)
    good = _bridge(loop, inbox, lambda sample: "item")
    dropped = _bridge(loop, inbox, lambda sample: None)
    raising = _bridge(loop, inbox, lambda sample: 1 / 0)  # type: ignore[arg-type,return-value]
    await asyncio.to_thread(good, _FakeSample())  # as from a zenoh thread
    await asyncio.to_thread(dropped, _FakeSample())
    await asyncio.to_thread(raising, _FakeSample())
    assert await asyncio.wait_for(inbox.get(), 2.0) == "item"
    await asyncio.sleep(0.01)
    assert inbox.received == 1


def test_mission_config_from_the_plan_parameters() -> None:
    params = MissionParameters(
        swath_m=40.0,
        lane_spacing_m=32.0,
        camera_fov_deg=80.0,
        confirmation_frames=7,
        orbit_rate_deg_s=4.0,
    )
    config = MissionConfig.from_plan(params, drone_id=3, identify_hold_s=5.0)
    assert config.drone_id == 3 and config.confirmation_frames == 7
    assert config.camera.fov_h_rad == pytest.approx(0.0 + 80.0 * 3.141592653589793 / 180.0)
    assert config.orbit_rate_rad_s == pytest.approx(4.0 * 3.141592653589793 / 180.0)
    assert config.identify_hold_s == 5.0 and config.recruit_distance_m == 300.0
