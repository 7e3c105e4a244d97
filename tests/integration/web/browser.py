"""A headless Debian chromium driven by selenium for the live map's tests, and the
`groundstation web` process they open (skipped, with the reason, when chromium is missing)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from tests.support.waits import wait_until

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,800")


def skip_without_chromium() -> None:
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip("Debian's chromium and chromium-driver are not installed (.ci/run installs "
                    "them with apt-get when it can)")


@contextmanager
def chromium() -> Iterator[Any]:
    """A selenium WebDriver on a headless chromium with a new empty profile; quit at the end."""
    skip_without_chromium()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="sar-web-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def start_web(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """`groundstation web ARGS` as a process, once it printed its address."""
    out = log.open("wb")
    proc = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "web", *args],
                            stdout=out, stderr=subprocess.STDOUT)
    out.close()
    wait_until("groundstation web serving", lambda: "web: http://" in log.read_text(), 30.0,
               lambda: None if proc.poll() is None else f"groundstation web ({log.read_text()})")
    return proc


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)


def text_of(driver: Any, element_id: str) -> str:
    """An element's text, "" when it is not there (yet)."""
    found = driver.find_elements("id", element_id)
    return str(found[0].text) if found else ""


def attribute(driver: Any, element_id: str, name: str) -> str | None:
    found = driver.find_elements("id", element_id)
    return found[0].get_attribute(name) if found else None


_READ_PAGE = """
const rows = (sel) => Array.from(document.querySelectorAll(sel)).map((tr) => {
  const cells = Array.from(tr.children).map((td) => td.textContent);
  return Object.assign({id: tr.id, cells: cells}, tr.dataset);
});
const drawn = (sel) => Array.from(document.querySelectorAll(sel)).map((g) =>
  Object.assign({id: g.id, visible: g.getAttribute("visibility") !== "hidden"}, g.dataset));
return {
  conn: document.getElementById("conn").dataset.state,
  mission: document.getElementById("mission").textContent,
  drones: rows("#drones tbody tr"), targets: rows("#targets tbody tr"),
  drawn_drones: drawn("#g-drones > g"), drawn_targets: drawn("#g-targets > g"),
  trails: Object.fromEntries(Array.from(document.querySelectorAll("#g-trails polyline")).map(
    (p) => [p.id, (p.getAttribute("points") || "").split(" ").filter((s) => s).length])),
  alerts: Array.from(document.querySelectorAll("#alerts li")).map((li) => li.dataset.kind),
  result: Object.assign({text: document.getElementById("cmd-result").textContent},
                        document.getElementById("cmd-result").dataset),
  confirm_open: !document.getElementById("confirm").hidden,
  confirm_text: document.getElementById("confirm-text").textContent,
};
"""


def read_page(driver: Any) -> dict[str, Any]:
    """What the page shows, read from its DOM in one go (the tables are redrawn every frame)."""
    page: dict[str, Any] = driver.execute_script(_READ_PAGE)
    page["drone_rows"] = {int(r["id"].removeprefix("row-drone-")): r for r in page["drones"]}
    return page
