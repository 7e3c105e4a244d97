"""issue 14's acceptance: the paper's simulated mission watched in a real browser. One mission for
the module: `groundstation web` connects to the simulation's zenoh session, a headless chromium
opens the page, and the tests read the page's DOM in mission order: the three drones appear and
move; drone 1's target appears when it detects it and turns identified (a screenshot then; with
SAR_WEB_SCREENSHOT=PATH it is also saved there, e.g. docs/web-identified.png); a cancelled
confirmation sends nothing; the abort button, confirmed, makes every drone land; a second map
started after the identification shows the target; the run's HTML report replays it."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from groundstation.processes import ProcessGroup, free_port
from groundstation.report import write_report
from groundstation.scenario import SimulationSpec
from groundstation.simulate import Simulation
from groundstation.web.htmlreport import write_html
from swarmcore.bus import BusConfig
from swarmcore.plan import Plan
from swarmcore.wire import Keys
from tests.integration.web.browser import (
    chromium,
    read_page,
    skip_without_chromium,
    start_web,
    stop,
)
from tests.support.waits import wait_until

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]

DRONES = (1, 2, 3)


class WatchedSimulation(Simulation):
    """The simulation, telling the test where its own zenoh session listens."""

    def __init__(self, spec: SimulationSpec, out: Path) -> None:
        super().__init__(spec, out)
        self.endpoint: str | None = None
        self.listening = threading.Event()

    async def _watch(self, group: ProcessGroup, plan: Plan, keys: Keys,
                     bus_config: BusConfig) -> None:
        self.endpoint = bus_config.listen[0]
        self.listening.set()
        await super()._watch(group, plan, keys, bus_config)


@dataclass
class Mission:
    sim: WatchedSimulation
    thread: threading.Thread
    web: subprocess.Popen[bytes]
    driver: Any
    out: Path
    result: dict[str, Any] = field(default_factory=dict)

    def alive(self) -> str | None:
        if self.web.poll() is not None:
            return "groundstation web"
        return None if self.thread.is_alive() else "the simulation"


def _drone(mission: Mission, sysid: int) -> dict[str, Any]:
    return dict(read_page(mission.driver)["drone_rows"].get(sysid, {}))


def _phases(mission: Mission) -> dict[int, str | None]:
    rows = read_page(mission.driver)["drone_rows"]
    return {s: rows.get(s, {}).get("phase") for s in DRONES}


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mission]:
    skip_without_chromium()
    out = tmp_path_factory.mktemp("web") / "run"
    out.mkdir()
    sim = WatchedSimulation(SimulationSpec(speedup=5.0, timeout_s=200.0), out)
    result: dict[str, Any] = {}

    def fly() -> None:
        result.update(sim.run())

    thread = threading.Thread(target=fly, name="simulation", daemon=True)
    thread.start()
    assert sim.listening.wait(120.0), "the simulation never opened its zenoh session"
    port = free_port(socket.SOCK_STREAM)
    web = start_web([str(out / "plan"), "--key-dir", str(out / "keys"), "--connect",
                     str(sim.endpoint), "--http", f"127.0.0.1:{port}"], out / "web.log")
    try:
        with chromium() as driver:
            driver.get(f"http://127.0.0.1:{port}/")
            yield Mission(sim, thread, web, driver, out, result)
    finally:
        stop(web)
        thread.join(200.0)


def test_the_three_drones_appear_and_move(mission: Mission) -> None:
    driver = mission.driver
    wait_until("the page connected", lambda: read_page(driver)["conn"] == "open", 20.0,
               mission.alive)
    assert read_page(driver)["mission"] == "paper"

    def positions() -> dict[int, tuple[float, float]]:
        rows = read_page(driver)["drone_rows"]
        return {s: (float(rows[s]["x"]), float(rows[s]["y"])) for s in DRONES
                if "x" in rows.get(s, {})}

    wait_until("three drones on the page with a position", lambda: len(positions()) == 3, 90.0,
               mission.alive)
    first = positions()

    def moved() -> bool:
        now = positions()
        return len(now) == 3 and all(math.dist(now[s], first[s]) > 5.0 for s in DRONES)

    wait_until("every drone moved 5 m on the page", moved, 60.0, mission.alive)
    page = read_page(driver)
    assert {d["id"] for d in page["drawn_drones"] if d["visible"]} >= {
        f"drone-{s}" for s in DRONES}
    assert all(page["trails"].get(f"trail-{s}", 0) >= 3 for s in DRONES), page["trails"]
    row = page["drone_rows"][1]
    assert row["control"] == "companion"
    assert row["cells"][4].endswith("%")  # battery
    assert row["link"] == "ok"


def _target(mission: Mission) -> dict[str, Any] | None:
    targets = read_page(mission.driver)["targets"]
    return dict(targets[0]) if targets else None


def test_the_target_appears_when_drone_1_detects_it_and_turns_identified(
        mission: Mission) -> None:
    driver = mission.driver
    wait_until("a target on the page", lambda: _target(mission) is not None, 120.0,
               mission.alive)
    target = _target(mission)
    assert target is not None and target["status"] in ("suspected", "confirmed")
    assert target["cells"][6] == "1"  # detected by drone 1
    assert _phases(mission)[1] in ("inspect", "identify")
    target_id = target["id"].removeprefix("row-target-")
    wait_until("the target identified on the page",
               lambda: (_target(mission) or {}).get("status") == "identified", 120.0,
               mission.alive)
    page = read_page(driver)
    [drawn] = [t for t in page["drawn_targets"] if t["id"] == f"target-{target_id}"]
    assert drawn["status"] == "identified"
    assert page["alerts"][0] == "suspected" and "identified" in page["alerts"]  # time-ordered
    shot = mission.out / "web-identified.png"
    assert driver.save_screenshot(str(shot))
    if os.environ.get("SAR_WEB_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["SAR_WEB_SCREENSHOT"])


def test_a_map_started_after_the_identification_shows_the_target(mission: Mission) -> None:
    """A second `groundstation web` started now learns the target from the drones' answers
    (monitor.watch asks them what they know) and shows it identified."""
    port = free_port(socket.SOCK_STREAM)
    late = start_web([str(mission.out / "plan"), "--key-dir", str(mission.out / "keys"),
                      "--connect", str(mission.sim.endpoint), "--http", f"127.0.0.1:{port}",
                      "--read-only"], mission.out / "web-late.log")
    driver = mission.driver
    live_tab = driver.current_window_handle
    try:
        driver.switch_to.new_window("tab")
        driver.get(f"http://127.0.0.1:{port}/")
        wait_until("the late map shows the target identified",
                   lambda: [t["status"] for t in read_page(driver)["targets"]]
                   == ["identified"], 20.0, mission.alive)
        page = read_page(driver)
        assert page["targets"][0]["cells"][6] == "1"  # detected by drone 1
        assert len(page["drones"]) == 3
        driver.close()
    finally:
        driver.switch_to.window(live_tab)
        stop(late)


def test_a_cancelled_confirmation_sends_nothing(mission: Mission) -> None:
    driver = mission.driver
    driver.find_element("id", "btn-return").click()
    page = read_page(driver)
    assert page["confirm_open"] and "Return" in page["confirm_text"]
    driver.find_element("id", "confirm-no").click()
    page = read_page(driver)
    assert not page["confirm_open"]
    assert page["result"]["text"] == ""


def test_the_abort_button_confirmed_makes_every_drone_land(mission: Mission) -> None:
    driver = mission.driver
    driver.find_element("id", "btn-abort").click()
    assert "ABORT" in read_page(driver)["confirm_text"]
    driver.find_element("id", "confirm-yes").click()
    wait_until("the abort acknowledged", lambda: read_page(driver)["result"].get("type") == "ack",
               20.0, mission.alive)
    assert "sent abort to every drone" in read_page(driver)["result"]["text"]
    wait_until("every drone landing or landed on the page",
               lambda: all(p in ("land", "landed") for p in _phases(mission).values()),
               30.0, mission.alive)
    mission.thread.join(120.0)
    assert not mission.thread.is_alive(), "the companions did not end after the abort"
    for sysid in DRONES:  # each obeyed the signed abort: it landed where it was
        changes = [(r["detail"], r["reason"]) for r in _records(mission, sysid)
                   if r.get("what") == "phase_change"]
        assert ("land", "operator abort") in changes, changes
        assert changes[-1][0] == "landed", changes


def test_the_run_as_one_html_page_replays_on_the_same_map(mission: Mission) -> None:
    summary = write_report(mission.out, mission.result)
    path = write_html(mission.out, summary)
    text = path.read_text()
    assert "<script src" not in text and 'rel="stylesheet"' not in text  # all inlined
    assert "https://" not in text and "http://" not in text.replace(
        'xmlns="http://www.w3.org/2000/svg"', "").replace('"http://www.w3.org/2000/svg"', "")
    driver = mission.driver
    driver.get(path.as_uri())
    page = read_page(driver)
    assert page["conn"] == "replay" and page["mission"] == "paper"
    assert [t["status"] for t in page["targets"]] == ["identified"]  # at the end of the run
    assert {d["id"] for d in page["drawn_drones"]} == {f"drone-{s}" for s in DRONES}
    assert len(driver.find_elements("css selector", "#report img")) >= 3  # the figures
    driver.execute_script("const s = document.getElementById('replay-t'); s.value = 0; "
                          "s.oninput();")
    assert read_page(driver)["targets"] == []  # before the detection: no target yet


def _records(mission: Mission, sysid: int) -> list[dict[str, Any]]:
    path = mission.out / "logs" / f"drone{sysid}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
