// The SAR swarm's live map: the plan's layer and the swarm's frames drawn in SVG, in the
// mission frame (x east, y north, metres; SVG's y points down, so every y is negated).
// Live: frames come over the websocket /ws (groundstation web). Replay: window.SAR_REPLAY
// holds a run's layer, tracks and alerts (groundstation report --html) and a slider picks the
// time. No library, nothing fetched from elsewhere.
"use strict";
(function () {
  const SVGNS = "http://www.w3.org/2000/svg";
  const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
    "#17becf", "#bcbd22", "#7f7f7f"];
  const RANK = { suspected: 0, dismissed: 1, confirmed: 2, identified: 3 };
  const CONFIRM_TEXT = {
    start: "Start the mission",
    abort: "ABORT: land where they are",
    return: "Return: fly home and land",
    resume: "Resume: hand the vehicle back to its companion and go on with the mission",
  };
  const $ = (id) => document.getElementById(id);
  const view = { layer: null, span: 100, trails: {}, bounds: null, drawnBounds: null };
  let ws = null;
  let retryMs = 500;
  let nextId = 1;
  let pending = null;

  function el(tag, attrs, parent) {
    const node = document.createElementNS(SVGNS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (parent) parent.appendChild(node);
    return node;
  }
  function pts(ring) { return ring.map((p) => `${p[0]},${-p[1]}`).join(" "); }
  function color(id) { return COLORS[(id - 1) % COLORS.length]; }
  function fmt(v, digits) { return v === null || v === undefined ? "-" : Number(v).toFixed(digits); }
  function cell(tr, text, cls) {
    const td = document.createElement("td");
    td.textContent = text;
    if (cls) td.className = cls;
    tr.appendChild(td);
  }

  // ------------------------------------------------------------------ extent
  function grow(b, x, y) {
    if (x === null || y === null || x === undefined || y === undefined) return;
    b[0] = Math.min(b[0], x); b[1] = Math.min(b[1], y);
    b[2] = Math.max(b[2], x); b[3] = Math.max(b[3], y);
  }
  function layerBounds(layer) {
    const b = [Infinity, Infinity, -Infinity, -Infinity];
    const rings = [];
    if (layer.area) rings.push(layer.area.exterior);
    for (const d of Object.values(layer.drones || {})) {
      for (const r of d.region) rings.push(r.exterior);
      rings.push(d.lanes);
      rings.push([d.start]);
    }
    for (const ring of rings) for (const p of ring) grow(b, p[0], p[1]);
    return b;
  }
  function fit(b) {
    if (!isFinite(b[0])) return;
    const margin = Math.max(10, 0.04 * Math.max(b[2] - b[0], b[3] - b[1]));
    const x0 = b[0] - margin, y0 = b[1] - margin;
    const w = b[2] - b[0] + 2 * margin, h = b[3] - b[1] + 2 * margin;
    $("map").setAttribute("viewBox", `${x0} ${-(y0 + h)} ${w} ${h}`);
    view.span = Math.max(w, h);
    view.drawnBounds = b.slice();
  }

  // ------------------------------------------------------------------ the plan's layer
  function drawLayer(layer) {
    view.layer = layer;
    $("mission").textContent = layer.mission;
    document.title = `SAR swarm ${layer.mission}: live map`;
    const g = $("g-layer");
    g.replaceChildren();
    $("g-background").replaceChildren();
    view.bounds = layerBounds(layer);
    fit(view.bounds);
    const font = view.span / 70;
    if (layer.background) {
      const [w, s, e, n] = layer.background.bounds;
      el("image", { href: layer.background.url, x: w, y: -n, width: e - w, height: n - s,
        preserveAspectRatio: "none" }, $("g-background"));
    }
    if (layer.area) el("polygon", { class: "area", points: pts(layer.area.exterior) }, g);
    for (const [id, d] of Object.entries(layer.drones || {})) {
      for (const r of d.region) {
        el("polygon", { class: "region", points: pts(r.exterior), "data-drone": id }, g);
        for (const hole of r.holes) el("polygon", { class: "nofly", points: pts(hole) }, g);
      }
      for (const nf of d.no_fly) el("polygon", { class: "nofly", points: pts(nf.exterior) }, g);
      el("polyline", { class: "lane", points: pts(d.lanes), "data-drone": id }, g);
      el("circle", { class: "start", cx: d.start[0], cy: -d.start[1], r: font / 3 }, g);
    }
    const select = $("cmd-drone");
    for (const id of Object.keys(layer.drones || {})) {
      if (!select.querySelector(`option[value="${id}"]`)) {
        const o = document.createElement("option");
        o.value = id; o.textContent = `drone ${id}`;
        select.appendChild(o);
      }
    }
    document.body.dataset.readOnly = layer.read_only ? "yes" : "no";
    for (const b of document.querySelectorAll(".buttons button")) b.disabled = !!layer.read_only;
  }

  // ------------------------------------------------------------------ the swarm's frame
  function svgChild(parent, id, tag, attrs) {
    let node = document.getElementById(id);
    if (!node) node = el(tag, Object.assign({ id }, attrs || {}), parent);
    return node;
  }
  function drawDrone(d) {
    const font = view.span / 70;
    const g = svgChild($("g-drones"), `drone-${d.id}`, "g", { class: "drone" });
    g.dataset.link = d.link;
    g.dataset.phase = d.phase || "";
    const hasPose = d.x !== undefined && d.x !== null;
    g.setAttribute("visibility", hasPose ? "visible" : "hidden");
    if (!hasPose) return;
    g.dataset.x = d.x; g.dataset.y = d.y;
    if (!g.firstChild) {
      el("circle", { r: font * 0.55, fill: color(d.id) }, g);
      el("line", {}, g);
      el("text", { "font-size": font }, g);
    }
    const [circle, line, text] = g.childNodes;
    circle.setAttribute("cx", d.x); circle.setAttribute("cy", -d.y);
    const len = font * 1.6;
    line.setAttribute("x1", d.x); line.setAttribute("y1", -d.y);
    line.setAttribute("x2", d.x + len * Math.cos(d.yaw)); line.setAttribute("y2", -d.y - len * Math.sin(d.yaw));
    text.setAttribute("x", d.x + font * 0.8); text.setAttribute("y", -d.y - font * 0.8);
    text.textContent = String(d.id);
    const tip = g.querySelector("title") || el("title", {}, g);
    tip.textContent = `drone ${d.id}: ${d.phase || "-"}, ${d.control || "-"}`;
    const trail = view.trails[d.id] || (view.trails[d.id] = []);
    const last = trail[trail.length - 1];
    if (!last || Math.hypot(last[0] - d.x, last[1] - d.y) >= 1.0) trail.push([d.x, d.y]);
    if (trail.length > 2000) trail.splice(0, trail.length - 2000);
    const tl = svgChild($("g-trails"), `trail-${d.id}`, "polyline",
      { class: "trail", stroke: color(d.id) });
    tl.setAttribute("points", pts(trail));
    const fp = svgChild($("g-footprints"), `fp-${d.id}`, "polygon", { class: "footprint" });
    if (d.footprint) { fp.setAttribute("points", pts(d.footprint)); fp.removeAttribute("visibility"); }
    else fp.setAttribute("visibility", "hidden");
    if (view.bounds) {
      grow(view.bounds, d.x, d.y);
      const b = view.bounds, o = view.drawnBounds;
      if (!o || b[0] < o[0] || b[1] < o[1] || b[2] > o[2] || b[3] > o[3]) fit(b);
    }
  }
  function drawTarget(t) {
    const font = view.span / 70;
    const g = svgChild($("g-targets"), `target-${t.id}`, "g", { class: "target" });
    g.dataset.status = t.status;
    if (t.x === null || t.y === null) return;
    if (!g.firstChild) {
      el("circle", { class: "spread" }, g);
      el("path", {}, g);
      el("text", { "font-size": font }, g);
    }
    const [spread, cross, text] = g.childNodes;
    spread.setAttribute("cx", t.x); spread.setAttribute("cy", -t.y);
    spread.setAttribute("r", Math.max(t.spread_m || 0, font * 0.4));
    const c = font * 0.7;
    cross.setAttribute("d", `M${t.x - c},${-t.y - c}L${t.x + c},${-t.y + c}M${t.x - c},${-t.y + c}L${t.x + c},${-t.y - c}`);
    text.setAttribute("x", t.x + c * 1.3); text.setAttribute("y", -t.y + c * 1.6);
    text.textContent = `${t.id} ${t.status}`;
  }
  function fillDrones(drones) {
    const body = document.querySelector("#drones tbody");
    body.replaceChildren();
    for (const d of drones) {
      const tr = document.createElement("tr");
      tr.id = `row-drone-${d.id}`;
      tr.dataset.link = d.link; tr.dataset.phase = d.phase || ""; tr.dataset.control = d.control || "";
      if (d.x !== undefined && d.x !== null) { tr.dataset.x = d.x; tr.dataset.y = d.y; }
      cell(tr, d.id);
      cell(tr, d.link, "link");
      cell(tr, d.phase || "-", "phase");
      cell(tr, d.control === "pilot" ? "PILOT" : (d.control || "-"), "control");
      cell(tr, d.battery === null || d.battery === undefined ? "-" : `${Math.round(100 * d.battery)}%`, "battery");
      cell(tr, fmt(d.age_s, 1), "age");
      cell(tr, fmt(d.x, 1)); cell(tr, fmt(d.y, 1)); cell(tr, fmt(d.z, 1));
      cell(tr, d.patrol === undefined ? "-" : (d.patrol >= 1 ? "done" : `${Math.floor(100 * d.patrol)}%`));
      cell(tr, d.target || "-", "target");
      body.appendChild(tr);
    }
  }
  function fillTargets(targets) {
    const body = document.querySelector("#targets tbody");
    body.replaceChildren();
    for (const t of targets) {
      const tr = document.createElement("tr");
      tr.id = `row-target-${t.id}`;
      tr.dataset.status = t.status;
      cell(tr, t.id);
      cell(tr, t.status, "status");
      cell(tr, fmt(t.x, 1)); cell(tr, fmt(t.y, 1)); cell(tr, fmt(t.spread_m, 1));
      cell(tr, fmt(t.confidence, 2)); cell(tr, t.detector);
      cell(tr, (t.reporters || []).join(","));
      body.appendChild(tr);
    }
  }
  function fillAlerts(alerts, clock) {
    const list = $("alerts");
    list.replaceChildren();
    for (const a of alerts) {
      const li = document.createElement("li");
      li.dataset.kind = a.kind;
      li.textContent = `${clock(a.t)}  ${a.kind}  ${a.target}  drone ${a.drone}  (${fmt(a.x, 1)}, ${fmt(a.y, 1)})` +
        (a.count > 1 ? `  ×${a.count} until ${clock(a.last_t)}` : "");
      list.appendChild(li);
    }
  }
  function wallClock(t) { return new Date(t * 1000).toISOString().substring(11, 19); }
  function render(frame, clock) {
    if (frame.trails) {
      for (const [id, trail] of Object.entries(frame.trails)) view.trails[id] = trail.slice();
    }
    const seen = new Set(frame.drones.map((d) => `drone-${d.id}`));
    for (const g of Array.from($("g-drones").children)) if (!seen.has(g.id)) g.remove();
    for (const d of frame.drones) drawDrone(d);
    for (const t of frame.targets) drawTarget(t);
    fillDrones(frame.drones);
    fillTargets(frame.targets);
    fillAlerts(frame.alerts, clock || wallClock);
    document.body.dataset.frame = frame.seq;
  }

  // ------------------------------------------------------------------ live: the websocket
  function setConn(stateName, text) { const c = $("conn"); c.dataset.state = stateName; c.textContent = text; }
  function connect() {
    const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`;
    ws = new WebSocket(url);
    ws.onopen = () => { retryMs = 500; setConn("open", "live"); };
    ws.onmessage = (event) => {
      let msg;
      try { msg = JSON.parse(event.data); } catch (e) { return; }
      if (msg.type === "layer") drawLayer(msg.layer);
      else if (msg.type === "frame" || msg.type === "snapshot") {
        render(msg);
        $("clock").textContent = wallClock(msg.t) + " UTC";
      } else if (msg.type === "ack" || msg.type === "error") showResult(msg);
    };
    ws.onclose = () => {
      ws = null;
      setConn("lost", `connection lost: reconnecting in ${(retryMs / 1000).toFixed(1)} s`);
      setTimeout(connect, retryMs);
      retryMs = Math.min(5000, retryMs * 2);
    };
  }
  function showResult(msg) {
    const out = $("cmd-result");
    out.className = msg.type === "error" ? "error" : "";
    out.dataset.type = msg.type;
    out.textContent = msg.type === "error" ? `refused: ${msg.error}` :
      `sent ${msg.kind} to ${msg.drone ? "drone " + msg.drone : "every drone"} (${msg.puts} signed puts)`;
  }
  function ask(kind) {
    const drone = $("cmd-drone").value;
    const who = drone && kind !== "start" ? `drone ${drone}` : "every drone";
    const inS = Number($("cmd-in").value || 0);
    pending = { type: "command", kind, id: nextId++ };
    if (drone && kind !== "start") pending.drone = Number(drone);
    if (kind === "start") pending.in_s = inS;
    $("confirm-text").textContent = `${CONFIRM_TEXT[kind]}: ${who}` +
      (kind === "start" ? `, in ${inS} s` : "") + ". Send?";
    $("confirm").hidden = false;
  }
  function confirmed(yes) {
    $("confirm").hidden = true;
    const command = pending;
    pending = null;
    if (!yes || !command) return;
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      showResult({ type: "error", error: "not connected: nothing sent" });
      return;
    }
    ws.send(JSON.stringify(command));
    $("cmd-result").textContent = `sending ${command.kind}…`;
  }

  // ------------------------------------------------------------------ replay of a run
  function replayFrame(data, t) {
    const drones = [];
    const trails = {};
    for (const [id, track] of Object.entries(data.tracks)) {
      let lo = 0, hi = track.length - 1;
      if (hi < 0 || track[0][0] > t) continue;
      while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (track[mid][0] <= t) lo = mid; else hi = mid - 1; }
      const s = track[lo];
      trails[id] = track.slice(Math.max(0, lo - 1500), lo + 1).map((p) => [p[1], p[2]]);
      const fov = data.layer.fov_deg || 90;
      const half = s[3] * Math.tan((fov * Math.PI) / 360);
      const c = Math.cos(s[4]), sn = Math.sin(s[4]);
      const fp = s[3] < 1 ? null : [[-half, -half], [half, -half], [half, half], [-half, half]]
        .map(([dx, dy]) => [s[1] + c * dx - sn * dy, s[2] + sn * dx + c * dy]);
      drones.push({ id: Number(id), link: "ok", phase: s[5], x: s[1], y: s[2], z: s[3], yaw: s[4],
        battery: s[6], footprint: fp, age_s: t - s[0] });
    }
    const targets = {};
    const alerts = [];
    for (const a of data.alerts) {  // a drone's repeats of one alert up to t, on one line
      if (a.t > t) break;
      const last = alerts[alerts.length - 1];
      if (last && last.kind === a.kind && last.target === a.target && last.drone === a.drone) {
        last.count += 1; last.last_t = a.t; last.x = a.x; last.y = a.y;
      } else alerts.push(Object.assign({}, a, { count: 1, last_t: a.t }));
    }
    for (const a of alerts) {
      const old = targets[a.target];
      if (!old || RANK[a.kind] >= RANK[old.status]) {
        targets[a.target] = { id: a.target, status: a.kind, x: a.x, y: a.y, detector: a.detector,
          confidence: a.confidence, reporters: [], spread_m: 0 };
      }
    }
    for (const a of alerts) {
      const tg = targets[a.target];
      if (!tg.reporters.includes(a.drone)) tg.reporters.push(a.drone);
    }
    return { seq: Math.round(t * 10), t, drones, targets: Object.values(targets), alerts, trails };
  }
  function startReplay(data) {
    setConn("replay", "replay of a run");
    $("commands").hidden = true;
    drawLayer(data.layer);
    const end = Math.max(1, ...Object.values(data.tracks).map((tr) => (tr.length ? tr[tr.length - 1][0] : 0)));
    const slider = $("replay-t");
    slider.max = end;
    $("replay").hidden = false;
    const show = () => {
      const t = Number(slider.value);
      view.trails = {};
      render(replayFrame(data, t), (s) => `t=${s.toFixed(0)} s`);
      $("replay-label").textContent = `t = ${t.toFixed(0)} s of ${end.toFixed(0)} s`;
    };
    slider.oninput = show;
    let timer = null;
    $("replay-play").onclick = () => {
      if (timer) { clearInterval(timer); timer = null; $("replay-play").textContent = "play"; return; }
      $("replay-play").textContent = "pause";
      timer = setInterval(() => {
        const next = Number(slider.value) + end / 300;
        slider.value = next >= end ? end : next;
        show();
        if (next >= end) $("replay-play").onclick();
      }, 100);
    };
    slider.value = end;
    show();
  }

  // ------------------------------------------------------------------ start
  for (const b of document.querySelectorAll(".buttons button")) b.onclick = () => ask(b.dataset.kind);
  $("confirm-yes").onclick = () => confirmed(true);
  $("confirm-no").onclick = () => confirmed(false);
  if (window.SAR_REPLAY) startReplay(window.SAR_REPLAY);
  else connect();
})();
