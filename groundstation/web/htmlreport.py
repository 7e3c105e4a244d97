"""`groundstation report RUN --html`: the run as one self-contained page, `RUN/report.html`.

The page is the live map's (`static/index.html`, `map.css`, `map.js`, inlined) in replay mode:
`window.SAR_REPLAY` carries the plan's layer, each drone's track from its flight log (the
companion's tick poses, at most one sample every `TRACK_STEP_S` of mission time, with phase and
battery) and the alerts it sent (`alert_out` events), and a slider (or play) picks the mission
time: the drones, their trails and footprints, the targets and the alert list as they were
then. Below the map: the summary (`summary.txt`'s lines) and the figures, inlined as PNG data.
Nothing is fetched when the page is opened; it works from a file or a USB stick.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from groundstation.report import summary_text
from groundstation.runlogs import RunLogs
from groundstation.web.mapdata import plan_layer

STATIC = Path(__file__).parent / "static"
TRACK_STEP_S = 0.5
REPORT_NAME = "report.html"


def replay_data(logs: RunLogs) -> dict[str, Any]:
    """What map.js replays: the layer, tracks [[t, x, y, z, yaw, phase, battery], ...] by
    drone and the alerts sent, in mission time."""
    tracks: dict[str, list[list[Any]]] = {}
    alerts: list[dict[str, Any]] = []
    for sysid, track in sorted(logs.tracks.items()):
        rows: list[list[Any]] = []
        last_t = -1e9
        for tick in track.ticks:
            if not tick.pose:
                continue
            t = logs.t_of(tick)
            if t - last_t < TRACK_STEP_S:
                continue
            last_t = t
            x, y, z, yaw = (round(float(v), 2) for v in tick.pose[:4])
            rows.append([round(t, 2), x, y, z, yaw, tick.phase,
                         None if tick.battery is None else round(tick.battery, 3)])
        tracks[str(sysid)] = rows
        for event in track.events:
            if event.what != "alert_out" or not isinstance(event.detail, dict):
                continue
            a = event.detail
            alerts.append({
                "t": round(logs.t_of(event), 2), "kind": a.get("kind"),
                "target": a.get("target_id"), "drone": sysid, "detector": a.get("detector"),
                "x": a.get("x_m"), "y": a.get("y_m"), "confidence": a.get("confidence"),
            })
    alerts.sort(key=lambda a: a["t"])  # map.js counts a drone's repeats up to the time shown
    layer = plan_layer(logs.plan, logs.plan.mission_id)
    layer["read_only"] = True
    return {"layer": layer, "tracks": tracks, "alerts": alerts}


def _script_json(data: Any) -> str:
    """JSON safe inside a <script> element."""
    return json.dumps(data, separators=(",", ":")).replace("</", "<\\/")


def report_page(logs: RunLogs, summary: dict[str, Any], run: Path) -> str:
    """The whole page as text."""
    page = (STATIC / "index.html").read_text(encoding="utf-8")
    css = (STATIC / "map.css").read_text(encoding="utf-8")
    js = (STATIC / "map.js").read_text(encoding="utf-8").replace("</", "<\\/")
    mission = html.escape(logs.plan.mission_id)
    figures = []
    for name in summary.get("figures", []):
        path = run / name
        if path.suffix == ".png" and path.is_file():
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            figures.append(f'<figure><img alt="{html.escape(path.stem)}" '
                           f'src="data:image/png;base64,{data}"><figcaption>'
                           f"{html.escape(path.name)}</figcaption></figure>")
    verdict = "SUCCESS" if summary.get("success") else "NOT ALL CHECKS PASSED"
    body = (
        f'<section id="report"><h2>Run summary: {verdict}</h2>'
        f'<pre id="summary">{html.escape(summary_text(summary))}</pre>'
        + "".join(figures) + "</section>"
    )
    page = page.replace('<link rel="stylesheet" href="/static/map.css">',
                        "<style>\n" + css + "\n#report { padding: 0 10px 20px; }\n"
                        "#report img { max-width: 100%; }\n</style>")
    page = page.replace('<script src="/static/map.js"></script>',
                        f"<script>window.SAR_REPLAY = {_script_json(replay_data(logs))};"
                        f"</script>\n<script>\n{js}\n</script>")
    page = page.replace("<title>SAR swarm: live map</title>",
                        f"<title>SAR swarm {mission}: run report</title>")
    return page.replace("</body>", body + "\n</body>")


def write_html(run: Path, summary: dict[str, Any], speedup: float | None = None) -> Path:
    """Write `run`/report.html for a run already summarized (`report.write_report`)."""
    logs = RunLogs(run, speedup)
    path = run / REPORT_NAME
    path.write_text(report_page(logs, summary, run), encoding="utf-8")
    return path
