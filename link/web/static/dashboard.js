// uavplan dashboard: draws the model's messages (link/web/model.py) on a Leaflet map in the
// mission's local frame (L.CRS.Simple: lat = north metres, lng = east metres; no tiles).
// The server pushes a full message, then deltas; this page never polls and sends only
// replay controls.
"use strict";
(function () {
  const PALETTE = ["#1d4ed8", "#c2410c", "#7c3aed", "#0f766e", "#be185d", "#4d7c0f", "#0369a1",
    "#a16207", "#6d28d9", "#047857", "#9d174d", "#1e40af"];
  const TRAIL_S = 120;
  const $ = (id) => document.getElementById(id);

  const dash = {
    layout: null, state: null, frames: 0, epoch: null,
    firstLostClock: {}, // vehicle id -> mission time shown when the page first drew it lost
    lastBytes: 0, maxBytes: 0, connects: 0,
    positions() { // vehicle id -> [x_m, y_m] as drawn (the markers' own coordinates)
      const out = {};
      for (const [id, v] of vehicles) { const ll = v.marker.getLatLng(); out[id] = [ll.lng, ll.lat]; }
      return out;
    },
    counts() { return { vehicles: vehicles.size, targets: targets.size, zones: zoneLayer.getLayers().length }; },
  };
  window.uavplanDash = dash;

  const map = L.map("map", { crs: L.CRS.Simple, minZoom: -10, maxZoom: 3, zoomSnap: 0.25,
    zoomDelta: 0.5, attributionControl: false, preferCanvas: true });
  L.control.scale({ imperial: false, position: "bottomright" }).addTo(map);
  const regionLayer = L.layerGroup().addTo(map);
  const zoneLayer = L.layerGroup().addTo(map);
  const targetLayer = L.layerGroup().addTo(map);
  const trackLayer = L.layerGroup().addTo(map);
  const vehicleLayer = L.layerGroup().addTo(map);
  const vehicles = new Map(); // id -> {marker, trail, trailPts, path, toTarget, row, color}
  const targets = new Map();  // id -> {circle, label, spec, row}
  let fitted = false;

  const ll = (x, y) => L.latLng(y, x);
  const fmtClock = (t) => {
    if (t === null || t === undefined) return "--:--:--";
    const s = Math.max(0, Math.floor(t));
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
    return `${String(h).padStart(2, "0")}:${String(m).padStart(2, "0")}:${String(r).padStart(2, "0")}`;
  };
  const fmtS = (s) => (s === null || s === undefined) ? "—" : s < 600 ? `${Math.round(s)} s` : `${(s / 60).toFixed(1)} min`;
  const colorOf = (id) => PALETTE[(id - 1) % PALETTE.length];
  // CI/I in [0, 1]: red (stale) -> amber -> green (fresh)
  const freshColor = (f) => `hsl(${Math.round(120 * Math.max(0, Math.min(1, f)))}, 75%, 40%)`;

  function drawLayout(layout) {
    regionLayer.clearLayers(); zoneLayer.clearLayers(); targetLayer.clearLayers();
    trackLayer.clearLayers(); vehicleLayer.clearLayers(); vehicles.clear(); targets.clear();
    $("vehicles").tBodies[0].replaceChildren(); $("events").replaceChildren();
    const [x0, y0, x1, y1] = layout.region;
    L.rectangle([ll(x0, y0), ll(x1, y1)], { color: "#334155", weight: 2, fill: true,
      fillColor: "#ffffff", fillOpacity: 0.55, interactive: false }).addTo(regionLayer);
    const step = niceStep(Math.max(x1 - x0, y1 - y0) / 8);
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step)
      L.polyline([ll(x, y0), ll(x, y1)], { color: "#cbd5e1", weight: 1, interactive: false }).addTo(regionLayer);
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step)
      L.polyline([ll(x0, y), ll(x1, y)], { color: "#cbd5e1", weight: 1, interactive: false }).addTo(regionLayer);
    for (const [id, x, y, r] of layout.zones) {
      L.circle(ll(x, y), { radius: r, color: "#b91c1c", weight: 2, fillColor: "#dc2626",
        fillOpacity: 0.28 }).bindTooltip(`forbidden zone ${id}`).addTo(zoneLayer);
    }
    for (const [id, r, info, tau, appears] of layout.targets) {
      const circle = L.circle(ll(0, 0), { radius: r, weight: 2, color: "#6b7280", dashArray: "6 5",
        fillColor: "#ffffff", fillOpacity: 0.6 });
      const label = L.tooltip({ permanent: true, direction: "center", className: "tlabel" });
      circle.bindTooltip(label);
      targets.set(id, { circle, spec: { r, info, tau, appears }, shown: false, key: "" });
    }
    $("mission-name").textContent = layout.name;
    const src = $("source");
    src.textContent = layout.source === "replay" ? "REPLAY" : "LIVE";
    src.classList.toggle("replay", layout.source === "replay");
    $("replay").hidden = layout.source !== "replay";
    document.body.classList.toggle("has-replay", layout.source === "replay");
    if (!fitted) { map.fitBounds([ll(x0, y0), ll(x1, y1)], { padding: [20, 20] }); fitted = true; }
  }

  function niceStep(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
    return 10 * p;
  }

  function arrowIcon(color, heading, lost, id) {
    const html = `<div class="uav${lost ? " lost" : ""}"><svg width="34" height="34" viewBox="-17 -17 34 34">
      <g transform="rotate(${heading})"><path d="M0,-14 L9,10 L0,5 L-9,10 Z" fill="${lost ? "#9ca3af" : color}"
      stroke="#ffffff" stroke-width="1.6" stroke-linejoin="round"/></g></svg><span class="tag">${id}${lost ? " LOST" : ""}</span></div>`;
    return L.divIcon({ html, className: "", iconSize: [0, 0] });
  }

  function vehicleOf(id) {
    let v = vehicles.get(id);
    if (v) return v;
    const color = colorOf(id);
    v = {
      color, heading: null, lost: null, trailPts: [],
      trail: L.polyline([], { color, weight: 2.5, opacity: 0.55, interactive: false }).addTo(trackLayer),
      path: L.polyline([], { color, weight: 2, opacity: 0.9, dashArray: "8 6", interactive: false }).addTo(trackLayer),
      toTarget: L.polyline([], { color, weight: 1, opacity: 0.7, dashArray: "2 5", interactive: false }).addTo(trackLayer),
      marker: L.marker(ll(0, 0), { keyboard: false, zIndexOffset: 1000 }).addTo(vehicleLayer),
    };
    const tr = document.createElement("tr");
    tr.innerHTML = `<td><i class="sw" style="background:${color}"></i>${id}</td><td class="mode"></td>
      <td><span class="link"></span></td><td class="num spd"></td><td class="num alt"></td>
      <td class="tgt"></td><td class="num eta"></td>`;
    tr.dataset.vehicle = id;
    v.row = tr;
    const body = $("vehicles").tBodies[0];
    const after = [...body.rows].find((r) => Number(r.dataset.vehicle) > id);
    body.insertBefore(tr, after || null);
    vehicles.set(id, v);
    return v;
  }

  function addTrail(id, flat) {
    const v = vehicleOf(id);
    for (let i = 0; i + 2 < flat.length; i += 3) {
      const t = flat[i];
      const last = v.trailPts.length ? v.trailPts[v.trailPts.length - 1][0] : -Infinity;
      if (t > last) v.trailPts.push([t, flat[i + 1], flat[i + 2]]);
    }
  }

  function drawState(st) {
    dash.state = st;
    const t = st.t;
    $("clock").textContent = fmtClock(t);
    $("clock").dataset.t = t === null ? "" : String(t);
    const posById = new Map();
    let lostN = 0;
    for (const [id, x, y, hdg, spd, alt, mode, plan, link, target, eta, lostSince] of st.vehicles) {
      const v = vehicleOf(id);
      const lost = link === "lost";
      if (lost) lostN += 1;
      if (lost && dash.firstLostClock[id] === undefined) dash.firstLostClock[id] = t;
      if (!lost) delete dash.firstLostClock[id];
      v.marker.setLatLng(ll(x, y));
      if (v.lost !== lost) {
        v.marker.setIcon(arrowIcon(v.color, hdg, lost, id)); v.heading = hdg; v.lost = lost;
      } else if (v.heading !== hdg) { // turn the arrow in place: no new DOM per update
        const g = v.marker.getElement() && v.marker.getElement().querySelector("g");
        if (g) g.setAttribute("transform", `rotate(${hdg})`);
        v.heading = hdg;
      }
      posById.set(id, [x, y]);
      while (v.trailPts.length && v.trailPts[0][0] < t - TRAIL_S) v.trailPts.shift();
      const pts = v.trailPts.map((p) => ll(p[1], p[2])); pts.push(ll(x, y));
      v.trail.setLatLngs(pts);
      v.target = lost ? null : target;
      const r = v.row;
      r.classList.toggle("lost", lost);
      r.querySelector(".mode").textContent = [mode, plan].filter(Boolean).join(" · ") || "—";
      const badge = r.querySelector(".link");
      badge.textContent = link; badge.className = `link ${link}`;
      r.dataset.link = link;
      // a lost vehicle's last telemetry is stale: not shown as if current
      r.querySelector(".spd").textContent = spd === null || lost ? "—" : spd.toFixed(1);
      r.querySelector(".alt").textContent = alt === null || lost ? "—" : String(Math.round(alt));
      r.querySelector(".tgt").textContent = target === null ? "—" : `T${target}`;
      r.querySelector(".eta").textContent = eta === null ? "—" : fmtS(eta);
    }
    const fl = $("fleet-link");
    fl.textContent = `${st.vehicles.length - lostN}/${st.vehicles.length} linked`;
    fl.classList.toggle("fleet-bad", lostN > 0);
    const many = targets.size > 40;
    for (const [id, x, y, active, lastVisit] of st.targets) {
      const g = targets.get(id);
      if (!g) continue;
      if (!active) { if (g.shown) { targetLayer.removeLayer(g.circle); g.shown = false; } continue; }
      if (!g.shown) { g.circle.addTo(targetLayer); g.shown = true; }
      g.circle.setLatLng(ll(x, y));
      let key, text;
      if (lastVisit === null) {
        key = "never";
        text = `T${id}`;
        if (g.key !== key) g.circle.setStyle({ color: "#6b7280", dashArray: "6 5", fillColor: "#ffffff", fillOpacity: 0.6 });
      } else {
        const age = Math.max(0, t - lastVisit);
        const f = Math.exp(-age / g.spec.tau);
        key = `v${Math.round(f * 40)}`;
        text = many ? `T${id}` : `T${id} ${f.toFixed(2)} · ${fmtS(age)}`;
        if (g.key !== key) {
          const c = freshColor(f);
          g.circle.setStyle({ color: c, dashArray: null, fillColor: c, fillOpacity: 0.25 + 0.35 * f });
        }
      }
      g.key = key;
      g.circle.setTooltipContent(text);
    }
    for (const [id, v] of vehicles) {
      const tg = v.target !== null && v.target !== undefined ? targets.get(v.target) : null;
      const p = posById.get(id);
      v.toTarget.setLatLngs(tg && p ? [ll(p[0], p[1]), tg.circle.getLatLng()] : []);
    }
    const k = st.kpi || {};
    $("kpi-info").textContent = k.information === undefined ? "—" : k.information.toFixed(2);
    $("kpi-coverage").textContent = k.coverage === null || k.coverage === undefined ? "—" : `${Math.round(100 * k.coverage)} %`;
    $("kpi-idle").textContent = k.worst_idle_s === undefined ? "—" : fmtS(k.worst_idle_s);
    $("kpi-idle").title = k.worst_idle_target ? `target T${k.worst_idle_target}` : "";
    $("kpi-idle-target").textContent = k.worst_idle_target ? `T${k.worst_idle_target}` : "";
    $("kpi-visits").textContent = k.visits === undefined ? "—" : String(k.visits);
  }

  function drawPaths(paths) {
    for (const [id, flat] of Object.entries(paths)) {
      const v = vehicleOf(Number(id));
      const pts = [];
      for (let i = 0; i + 1 < flat.length; i += 2) pts.push(ll(flat[i], flat[i + 1]));
      v.path.setLatLngs(pts);
    }
  }

  let spark = [];
  function addSpark(flat, reset) {
    if (reset) spark = [];
    for (let i = 0; i + 1 < flat.length; i += 2) {
      if (!spark.length || flat[i] > spark[spark.length - 1][0]) spark.push([flat[i], flat[i + 1]]);
    }
    if (spark.length > 600) spark = spark.filter((_, i) => i % 2 === 0);
    if (!spark.length) return;
    const t0 = spark[0][0], t1 = Math.max(spark[spark.length - 1][0], t0 + 1);
    const vmax = Math.max(1e-6, ...spark.map((p) => p[1]));
    $("spark-line").setAttribute("points", spark.map(([t, v]) =>
      `${(200 * (t - t0) / (t1 - t0)).toFixed(1)},${(38 - 36 * v / vmax).toFixed(1)}`).join(" "));
  }

  let lastEventSeq = 0;
  const KIND = { lost: "LOST", rejoined: "REJOIN", popup: "POP-UP", visit: "VISIT", refused: "REFUSED",
    start: "START", resume: "RESUME", error: "ERROR", finish: "END", stop: "STOP" };
  function addEvents(rows, reset) {
    const list = $("events");
    if (reset) { list.replaceChildren(); lastEventSeq = 0; }
    for (const [seq, t, kind, vid, tid, detail] of rows) {
      if (seq <= lastEventSeq) continue;
      lastEventSeq = seq;
      const li = document.createElement("li");
      li.className = kind;
      const who = [vid !== null ? `UAV ${vid}` : "", tid !== null ? `T${tid}` : ""].filter(Boolean).join(" → ");
      li.innerHTML = `<span class="t"></span><span class="k"></span><span class="d"></span>`;
      li.children[0].textContent = fmtClock(t);
      li.children[1].textContent = KIND[kind] || kind.toUpperCase();
      const text = kind === "start" || kind === "resume" ? "" : detail; // start: a JSON blob
      li.children[2].textContent = [who, text].filter(Boolean).join("  ") || (kind === "start" ? "mission started" : "");
      list.prepend(li);
    }
    while (list.children.length > 200) list.lastChild.remove();
  }

  // ---- replay controls ----
  let ws = null;
  let replay = null;
  let dragging = false;
  function send(obj) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj)); }
  $("play").addEventListener("click", () => send({ type: replay && replay.playing ? "pause" : "play" }));
  $("speed").addEventListener("change", (e) => send({ type: "speed", x: Number(e.target.value) }));
  const slider = $("slider");
  slider.addEventListener("input", () => { dragging = true; $("replay-time").textContent = `${fmtClock(Number(slider.value))} / ${fmtClock(replay ? replay.t1 : 0)}`; });
  slider.addEventListener("change", () => { dragging = false; send({ type: "seek", t: Number(slider.value) }); });
  function drawReplay(r) {
    replay = r;
    $("play").textContent = r.playing ? "❚❚" : "▶";
    $("play").dataset.playing = r.playing ? "1" : "0";
    slider.min = String(r.t0); slider.max = String(r.t1);
    if (!dragging) slider.value = String(r.t);
    if (!dragging) $("replay-time").textContent = `${fmtClock(r.t)} / ${fmtClock(r.t1)}`;
    const sel = $("speed");
    if (document.activeElement !== sel && String(r.speed) !== sel.value) {
      if (![...sel.options].some((o) => o.value === String(r.speed))) sel.add(new Option(`${r.speed}×`, String(r.speed)));
      sel.value = String(r.speed);
    }
  }

  function onMessage(msg) {
    if (msg.type === "full") {
      dash.layout = msg.layout; dash.epoch = msg.epoch;
      drawLayout(msg.layout);
      for (const [id, flat] of Object.entries(msg.trails)) addTrail(Number(id), flat);
      addEvents(msg.events, true);
      addSpark(msg.spark, true);
      drawPaths(msg.paths);
      drawState(msg.state);
    } else if (msg.type === "delta") {
      if (msg.epoch !== dash.epoch) return; // a full message follows
      for (const [id, flat] of Object.entries(msg.trails)) addTrail(Number(id), flat);
      addEvents(msg.events, false);
      addSpark(msg.spark, false);
      drawPaths(msg.paths);
      drawState(msg.state);
    }
    if (msg.replay) drawReplay(msg.replay);
    dash.frames += 1;
    lastMsgAt = performance.now();
  }

  // ---- connection, with reconnects (the server sends the full state first) ----
  let lastMsgAt = performance.now();
  setInterval(() => { // the server pushes at least every 0.5 s: silence means a stalled feed
    const conn = $("conn");
    if (ws && ws.readyState === WebSocket.OPEN && performance.now() - lastMsgAt > 3000) {
      conn.textContent = "no data"; conn.className = "badge conn-wait";
    } else if (ws && ws.readyState === WebSocket.OPEN) {
      conn.textContent = "connected"; conn.className = "badge conn-ok";
    }
  }, 1000);
  let backoff = 500;
  function connect() {
    const conn = $("conn");
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const token = new URLSearchParams(location.search).get("token");
    ws = new WebSocket(`${proto}//${location.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ""}`);
    dash.connects += 1;
    ws.onopen = () => { conn.textContent = "connected"; conn.className = "badge conn-ok"; backoff = 500; };
    ws.onmessage = (e) => {
      dash.lastBytes = e.data.length; dash.maxBytes = Math.max(dash.maxBytes, e.data.length);
      onMessage(JSON.parse(e.data));
    };
    ws.onclose = () => {
      conn.textContent = "reconnecting"; conn.className = "badge conn-bad";
      setTimeout(connect, backoff); backoff = Math.min(5000, backoff * 2);
    };
  }
  connect();
})();
