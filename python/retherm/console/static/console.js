// The retherm operator console's page: a WebSocket from the console server
// (python/retherm/console) keeps it live; the shot form, ABORT and RESET go
// through the console's JSON API, the access token riding in its cookie.
// No framework, no build step: plain DOM and a <canvas>.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const COLORS = { t: "#d92d20", r: "#98a2b3", p: "#1570ef", a: "#12b76a", d: "#7a5af8", grid: "#e4e7ec",
    ink: "#475467" };
  const CONSOLE_SILENCE_MS = 1000; // the server beats every 0.25 s: this long without a message is a lost console

  const page = {
    ws: null,
    lastMessageMs: 0,
    connected: false, // the engine, as the console says
    consoleUp: false, // the WebSocket to the console
    status: null,
    fields: [],
    live: null, // {shot_id, ended, marks, t_ms, temperature_c, reference_c, power_mw, state, dose}
    pendingShot: null, // the shot this page requested and awaits
    requested: null, // {shot_id, aim_c, duration_ms} of the last shot this page requested
    results: new Map(), // the latest results by shot id
    drawQueued: false,
  };

  // ---- formatting -------------------------------------------------------

  const num = (v, digits = 1) => (v === null || v === undefined || !Number.isFinite(v) ? "—" : v.toFixed(digits));
  const text = (id, s) => { $(id).textContent = s; };

  function message(s, kind = "") {
    const el = $("form-msg");
    el.textContent = s;
    el.className = "msg " + kind;
  }

  // ---- the engine's state ----------------------------------------------

  function showLink(link) {
    const up = page.consoleUp && link && link.connected;
    page.connected = !!up;
    const badge = $("link");
    if (!page.consoleUp) {
      badge.textContent = "CONSOLE DISCONNECTED";
      text("link-reason", "no connection to the console server; retrying");
    } else if (!up) {
      badge.textContent = "ENGINE LOST";
      text("link-reason", link ? link.reason : "");
    } else {
      badge.textContent = "ENGINE CONNECTED";
      text("link-reason", "");
    }
    badge.className = "badge " + (up ? "ok" : "lost");
    if (!up) showStatus(null); // never a stale state
    $("fire").disabled = !up;
  }

  function showStatus(s) {
    page.status = s;
    const st = $("state");
    if (!s) {
      st.textContent = page.consoleUp ? "ENGINE LOST" : "NO CONSOLE";
      st.className = "state unknown";
      for (const id of ["shot-id", "laser", "fault", "fault-reason", "realtime", "latency", "missed", "oa-rate",
        "oa-lost", "telemetry-dropped"]) text(id, "—");
      $("reset").disabled = true;
      showInterlocks(null);
      return;
    }
    st.textContent = s.state;
    st.className = "state " + s.state;
    text("shot-id", s.shot_id ? String(s.shot_id) : "—");
    text("laser", s.laser_mw === null ? "—" : `${num(s.laser_mw, 1)} mW (${s.laser_state})`);
    text("fault", s.fault === "none" ? "none" : s.fault);
    text("fault-reason", s.fault_reason || "—");
    text("realtime", s.realtime ? "yes" : "NO");
    text("latency", `${num(s.latency_p50_us, 0)} / ${num(s.latency_p99_us, 0)} / ${num(s.latency_max_us, 0)} µs`);
    text("missed", String(s.missed_periods));
    text("oa-rate", s.oa_rate_hz === null ? "—" : `${num(s.oa_rate_hz, 0)} Hz`);
    text("oa-lost", `${s.oa_lost} (duplicates ${s.oa_duplicates}, rejected ${s.oa_rejected})`);
    text("telemetry-dropped", String(s.telemetry_dropped));
    $("reset").disabled = !(s.state === "FAULT" || s.state === "DONE");
    showInterlocks(s);
  }

  // The interlocks as the engine knows them (interlock_t from the laser's bridge): said in words, the
  // colour only repeats it. Not required by the config, they hold no shot back: never shown READY/STANDBY then.
  function showInterlocks(s) {
    const rd = $("readiness");
    const cell = (id, value, cls = "") => { text(id, value); $(id).className = cls; };
    if (!s) {
      rd.textContent = "—";
      rd.className = "readiness unknown";
      text("readiness-why", page.consoleUp ? "engine lost: the interlocks are unknown" : "no console");
      for (const id of ["key", "estop", "foot", "interlock-age"]) cell(id, "—");
      return;
    }
    const age = s.interlock_age_ms;
    const heard = age !== null && Number.isFinite(age) && age >= 0;
    const bridge = !heard ? "no interlock message" : [!s.estop_released ? "E-stop pressed" : "",
      !s.key_on ? "key off" : !s.key_armed ? "key not armed" : "", !s.foot_switch ? "foot switch up" : ""]
      .filter((w) => w).join(", ");
    if (!s.interlock_required) {
      rd.textContent = "NOT REQUIRED";
      rd.className = "readiness not-required";
      text("readiness-why", `interlocks not required by the config: they neither hold back nor stop a shot ` +
        `(the engine would say ${s.readiness}${bridge ? ": " + bridge : ""})`);
    } else if (s.readiness === "READY") {
      rd.textContent = "READY";
      rd.className = "readiness READY";
      text("readiness-why", s.foot_switch ? "key armed, E-stop released, foot switch pressed: a shot may start"
        : "key armed, E-stop released; the foot switch is up: press it to fire");
    } else {
      rd.textContent = s.readiness; // STANDBY (or a name this page does not know: never shown as ready)
      rd.className = "readiness STANDBY";
      text("readiness-why", `no shot: ${bridge || "the interlock message is late"}`);
    }
    if (!heard) {
      for (const id of ["key", "estop", "foot"]) cell(id, "—");
      cell("interlock-age", "no interlock message", "alarm");
      return;
    }
    cell("key", s.key_on ? (s.key_armed ? "armed" : "on (not armed)") : "off", s.key_armed ? "" : "warn");
    cell("estop", s.estop_released ? "released" : "PRESSED", s.estop_released ? "" : "alarm");
    cell("foot", s.foot_switch ? "pressed" : "up");
    cell("interlock-age", age >= 10000 ? `${num(age / 1000, 1)} s` : `${num(age, 1)} ms`);
  }

  function showProgress(p) {
    if (!p) return;
    $("campaign").hidden = false;
    text("campaign-label", p.label);
    const bar = $("campaign-bar");
    bar.max = Math.max(1, p.shots_total);
    bar.value = p.shots_done;
    text("campaign-text", `${p.shots_done} / ${p.shots_total} shots${p.finished ? " (finished)" : ""}; ` +
      `config ${p.config}, site ${p.site} (#${p.site_index}), aim ${num(p.aim_c, 1)} °C; ` +
      `${p.faults} faults, ${p.repeats} repeats after host stalls`);
  }

  // ---- the shot table ---------------------------------------------------

  // The reason of a result, after its fault kind unless the reason already names it ("interlock: ...").
  function why(r) {
    if (!r.reason) return "";
    const kind = r.fault && r.fault !== "none" ? r.fault + ": " : "";
    return kind && !r.reason.startsWith(kind) ? kind + r.reason : r.reason;
  }

  // The dose at the end; with a target, whether it ended the irradiation and the calibration's 1 sd.
  function doseCell(r) {
    if (r.dose === null || r.dose === undefined) return "—";
    const sd = r.dose_rel_sd !== null && r.dose_rel_sd !== undefined ? ` ± ${num(100 * r.dose_rel_sd, 0)} %` : "";
    if (!r.dose_target) return `${precise(r.dose)}${sd}`;
    const how = r.dose_reached ? `reached at ${num(r.t_dose_ms, 0)} ms` : "target not reached";
    return `${precise(r.dose)}${sd} of ${precise(r.dose_target)} (${how})`;
  }

  // A dose spans decades: 3 significant digits.
  function precise(x) {
    return x === null || !Number.isFinite(x) ? "—" : Number(x.toPrecision(3)).toString();
  }

  function addShotRow(r) {
    const body = $("shots").tBodies[0];
    const old = body.querySelector(`tr[data-shot-id="${r.shot_id}"]`);
    const tr = document.createElement("tr");
    tr.dataset.shotId = String(r.shot_id);
    tr.dataset.outcome = r.outcome;
    const when = new Date(r.received_unix_s * 1000).toLocaleTimeString();
    const cells = [String(r.shot_id), when, r.outcome, num(r.aim_c, 1), num(r.t_rise_ms, 2), num(r.overshoot_pct, 2),
      num(r.m_fit_pct, 2), num(r.t_ratio_pct, 2), num(r.peak_power_mw, 1), num(r.energy_mj, 2), doseCell(r), why(r)];
    cells.forEach((c, i) => {
      const td = document.createElement("td");
      td.textContent = c;
      if (i === 2) td.className = r.outcome;
      tr.appendChild(td);
    });
    const td = document.createElement("td");
    if (r.csv) {
      const a = document.createElement("a");
      a.href = r.csv;
      a.download = `shot_${r.shot_id}.csv`;
      a.textContent = "CSV";
      a.className = "csv";
      td.appendChild(a);
    }
    tr.appendChild(td);
    if (old) old.replaceWith(tr); else body.prepend(tr);
  }

  function onResult(m) {
    const r = m.shot;
    addShotRow(r);
    page.results.set(r.shot_id, r); // the answer may come before the request's own response
    if (page.results.size > 100) page.results.delete(page.results.keys().next().value);
    if (m.trace) {
      page.live = m.trace;
      queueDraw();
    }
    if (r.shot_id === page.pendingShot) reportOutcome(r);
  }

  function reportOutcome(r) {
    page.pendingShot = null;
    if (r.outcome === "REJECTED") message(`The engine rejected shot ${r.shot_id}: ${r.reason}`, "error");
    else if (r.outcome === "FAULT") {
      const own = `${r.fault}: `; // "interlock: emergency stop pressed" is said once
      const reason = r.reason.startsWith(own) ? r.reason.slice(own.length) : r.reason;
      message(`Shot ${r.shot_id} ended in FAULT (${r.fault}): ${reason}`, "error");
    }
    else if (r.outcome === "STOPPED") message(`Shot ${r.shot_id} STOPPED (laser off, not latched): ${why(r)}`, "warn");
    else if (r.outcome !== "DONE") message(`Shot ${r.shot_id} ended ${r.outcome}: ${why(r)}`, "error");
    else message(`Shot ${r.shot_id} DONE: t_rise ${num(r.t_rise_ms, 1)} ms, M ${num(r.overshoot_pct, 2)} %`, "ok");
  }

  // ---- the live trace ---------------------------------------------------

  const COLUMNS = ["t_ms", "temperature_c", "reference_c", "power_mw", "state", "dose"];

  function onTelemetry(m) {
    if (page.live && page.live.shot_id === m.shot_id && page.live.ended) return; // that shot is already whole
    if (!page.live || page.live.shot_id !== m.shot_id) {
      page.live = { shot_id: m.shot_id, ended: false, marks: null };
      for (const c of COLUMNS) page.live[c] = [];
    }
    const live = page.live;
    // Rows by index: a batch already held (the snapshot) is skipped, a gap (dropped rows) stays a gap.
    const skip = Math.max(0, live.t_ms.length - m.first_index);
    for (let i = skip; i < m.t_ms.length; i++) for (const c of COLUMNS) live[c].push(m[c][i]);
    queueDraw();
  }

  function queueDraw() {
    if (page.drawQueued) return;
    page.drawQueued = true;
    requestAnimationFrame(() => { page.drawQueued = false; draw(); });
  }

  function extent(values, lo, hi) {
    for (const v of values) if (v !== null && Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    return [lo, hi];
  }

  function draw() {
    const cv = $("plot");
    const dpr = window.devicePixelRatio || 1;
    const w = cv.clientWidth || 900, h = Math.round(w * 0.4);
    if (cv.width !== Math.round(w * dpr)) { cv.width = Math.round(w * dpr); cv.height = Math.round(h * dpr); }
    const g = cv.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const live = page.live;
    const n = live ? live.t_ms.length : 0;
    cv.dataset.points = String(n);
    cv.dataset.shot = live ? String(live.shot_id) : "";
    cv.dataset.ended = live && live.ended ? "1" : "0";
    const omega = n && live.dose ? live.dose[n - 1] : null;
    text("plot-title", live ? `shot ${live.shot_id}${live.ended ? "" : " (running)"}` +
      (omega !== null && omega !== undefined ? ` · dose Ω ${precise(omega)}` : "") : "");

    const L = 56, R = 56, T = 10, gap = 26;
    const hT = Math.round((h - T - gap - 30) * 0.62), hP = h - T - gap - 30 - hT;
    const boxT = { x: L, y: T, w: w - L - R, h: hT }, boxP = { x: L, y: T + hT + gap, w: w - L - R, h: hP };
    const marks = live && live.marks;
    // A shot this page requested is drawn on its planned time and with its aim while it runs.
    const req = live && page.requested && page.requested.shot_id === live.shot_id ? page.requested : null;
    const [t0, t1] = extent(live ? live.t_ms : [], 0, req ? req.duration_ms : 50);
    const aim = marks ? marks.aim_c : req ? req.aim_c : null;
    let [y0, y1] = extent(live ? live.temperature_c.concat(live.reference_c) : [], 20, 30);
    if (aim !== null) [y0, y1] = extent([aim], y0, y1);
    y0 = Math.floor(y0 - 1); y1 = Math.ceil(y1 + 1);
    const [, p1raw] = extent(live ? live.power_mw : [], 0, 10);
    const p1 = Math.ceil(p1raw / 10) * 10 + 10;
    const X = (t) => boxT.x + (t - t0) / (t1 - t0 || 1) * boxT.w;
    const YT = (v) => boxT.y + boxT.h - (v - y0) / (y1 - y0) * boxT.h;
    const YP = (v) => boxP.y + boxP.h - v / p1 * boxP.h;

    axes(g, boxT, t0, t1, y0, y1, "°C", false);
    axes(g, boxP, t0, t1, 0, p1, "mW", true);
    if (!n) {
      g.fillStyle = COLORS.ink;
      g.fillText("no shot yet: the running shot is drawn here as it happens", boxT.x + 10, boxT.y + 20);
      return;
    }
    line(g, live.t_ms, live.reference_c, X, YT, COLORS.r, 1.5);
    line(g, live.t_ms, live.temperature_c, X, YT, COLORS.t, 2);
    line(g, live.t_ms, live.power_mw, X, YP, COLORS.p, 1.5, true);
    drawDose(g, live, marks ? marks.dose_target : req ? req.dose_target : 0, X, boxP);
    drawMarks(g, marks || { aim_c: aim, t_rise_ms: null, peak_t_ms: null }, X, YT, boxT);
  }

  // The dose so far on the power panel's right-hand scale (0 .. the larger of its last value and a target).
  function drawDose(g, live, target, X, b) {
    if (!live.dose || !live.dose.length) return;
    target = target || 0;
    const [, d1raw] = extent(live.dose, 0, target);
    if (!(d1raw > 0)) return;
    const d1 = niceStep(d1raw, 1) * Math.ceil(d1raw / niceStep(d1raw, 1));
    const YD = (v) => b.y + b.h - v / d1 * b.h;
    line(g, live.t_ms, live.dose, X, YD, COLORS.d, 1.5);
    g.save();
    g.fillStyle = COLORS.d;
    g.font = "11px system-ui, sans-serif";
    g.fillText(`Ω ${precise(d1)}`, b.x + b.w + 4, b.y + 10);
    g.fillText("0", b.x + b.w + 4, b.y + b.h);
    if (target > 0) {
      g.strokeStyle = COLORS.d; g.setLineDash([4, 3]);
      g.beginPath(); g.moveTo(b.x, YD(target)); g.lineTo(b.x + b.w, YD(target)); g.stroke();
      g.fillText(`target ${precise(target)}`, b.x + 4, YD(target) - 4);
    }
    g.restore();
  }

  function axes(g, b, t0, t1, v0, v1, unit, xlabels) {
    g.strokeStyle = COLORS.grid;
    g.fillStyle = COLORS.ink;
    g.lineWidth = 1;
    g.font = "11px system-ui, sans-serif";
    g.strokeRect(b.x, b.y, b.w, b.h);
    const vstep = niceStep(v1 - v0, 5), tstep = niceStep(t1 - t0, 8);
    for (let v = Math.ceil(v0 / vstep) * vstep; v <= v1; v += vstep) {
      const y = b.y + b.h - (v - v0) / (v1 - v0) * b.h;
      g.beginPath(); g.moveTo(b.x, y); g.lineTo(b.x + b.w, y); g.stroke();
      g.fillText(`${+v.toFixed(1)}`, b.x - 34, y + 4);
    }
    for (let t = Math.ceil(t0 / tstep) * tstep; t <= t1; t += tstep) {
      const x = b.x + (t - t0) / (t1 - t0 || 1) * b.w;
      g.beginPath(); g.moveTo(x, b.y); g.lineTo(x, b.y + b.h); g.stroke();
      if (xlabels) g.fillText(`${+t.toFixed(0)}`, x - 8, b.y + b.h + 14);
    }
    g.fillText(unit, b.x + 4, b.y + 12);
    if (xlabels) g.fillText("ms from loop start", b.x + b.w - 100, b.y + b.h + 26);
  }

  function niceStep(span, count) {
    const raw = Math.max(span, 1e-9) / count, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / p;
    return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * p;
  }

  // Every row is a vertex (the full 1 kHz); a null (no measurement) breaks the line.
  function line(g, ts, vs, X, Y, color, width, steps = false) {
    g.strokeStyle = color;
    g.lineWidth = width;
    g.beginPath();
    let pen = false, lastY = 0;
    for (let i = 0; i < ts.length; i++) {
      const t = ts[i], v = vs[i];
      if (t === null || v === null || !Number.isFinite(v)) { pen = false; continue; }
      const x = X(t), y = Y(v);
      if (!pen) g.moveTo(x, y);
      else { if (steps) g.lineTo(x, lastY); g.lineTo(x, y); }
      pen = true;
      lastY = y;
    }
    g.stroke();
  }

  function drawMarks(g, m, X, Y, b) {
    g.save();
    g.font = "12px system-ui, sans-serif";
    if (m.aim_c !== null) {
      g.strokeStyle = COLORS.a; g.lineWidth = 1.5; g.setLineDash([6, 4]);
      g.beginPath(); g.moveTo(b.x, Y(m.aim_c)); g.lineTo(b.x + b.w, Y(m.aim_c)); g.stroke();
      g.fillStyle = COLORS.a; g.fillText(`aim ${num(m.aim_c, 1)} °C`, b.x + b.w - 90, Y(m.aim_c) - 5);
    }
    if (m.t_rise_ms !== null) {
      g.strokeStyle = COLORS.ink; g.setLineDash([3, 3]);
      g.beginPath(); g.moveTo(X(m.t_rise_ms), b.y); g.lineTo(X(m.t_rise_ms), b.y + b.h); g.stroke();
      g.fillStyle = COLORS.ink; g.fillText(`t_rise ${num(m.t_rise_ms, 1)} ms`, X(m.t_rise_ms) + 4, b.y + b.h - 6);
    }
    if (m.peak_t_ms !== null && m.peak_temperature_c !== null) {
      g.setLineDash([]);
      const x = X(m.peak_t_ms), y = Y(m.peak_temperature_c);
      g.fillStyle = COLORS.t;
      g.beginPath(); g.arc(x, y, 4, 0, 2 * Math.PI); g.fill();
      g.fillText(`M ${num(m.overshoot_pct, 2)} %`, x + 6, y - 6);
    }
    g.restore();
  }

  // ---- the operator's requests -----------------------------------------

  async function api(path, body) {
    const r = await fetch(path, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body || {}),
      credentials: "same-origin",
    });
    let data = {};
    try { data = await r.json(); } catch (_e) { data = { error: `${r.status} ${r.statusText}` }; }
    return { ok: r.ok, status: r.status, data };
  }

  // The console's own ranges (sent in the snapshot; the server checks the same).
  function checkForm() {
    const values = {};
    for (const f of page.fields) {
      const input = document.querySelector(`#shot-form input[name="${f.name}"]`);
      input.classList.remove("invalid");
      const raw = input.value.trim();
      if (raw === "" && f.default !== null) { values[f.name] = f.default; continue; }
      const x = Number(raw);
      const above = f.low_open ? x > f.low : x >= f.low;
      const below = f.high_open ? x < f.high : x <= f.high;
      if (raw === "" || !Number.isFinite(x) || !above || !below) {
        input.classList.add("invalid");
        return { error: `${f.name} = ${raw === "" ? "(empty)" : raw} is out of range: must be in ${f.text}` };
      }
      values[f.name] = x;
    }
    return { values };
  }

  async function fire(ev) {
    ev.preventDefault();
    const { error, values } = checkForm();
    if (error) { message(error, "error"); return; }
    message("Sending the shot request…");
    const r = await api("/api/shot", values);
    if (!r.ok) { message(`Not sent: ${r.data.error}`, "error"); return; }
    page.pendingShot = r.data.shot_id;
    page.requested = { shot_id: r.data.shot_id, aim_c: values.aim_c, duration_ms: values.duration_ms,
      dose_target: values.dose_target };
    message(`Shot ${r.data.shot_id} requested; waiting for the engine…`);
    const answered = page.results.get(r.data.shot_id);
    if (answered) reportOutcome(answered);
  }

  async function abort() {
    const r = await api("/api/abort");
    message(r.ok ? `ABORT sent${r.data.warning ? ": " + r.data.warning : ""}` : `ABORT failed: ${r.data.error}`,
      "error");
  }

  function askReset() {
    const s = page.status;
    text("reset-what", s ? `${s.state}${s.fault !== "none" ? " — " + s.fault + ": " + s.fault_reason : ""}` : "");
    $("reset-dialog").showModal();
  }

  async function onResetDialogClose() {
    if ($("reset-dialog").returnValue !== "confirm") return;
    const r = await api("/api/reset", { confirm: true });
    message(r.ok ? "RESET sent" : `RESET not sent: ${r.data.error}`, r.ok ? "ok" : "error");
  }

  // ---- the connection ---------------------------------------------------

  function onMessage(ev) {
    page.lastMessageMs = Date.now();
    const m = JSON.parse(ev.data);
    switch (m.type) {
      case "snapshot":
        page.fields = m.fields;
        text("form-hint", m.fields.map((f) => `${f.name} ${f.text}`).join("; "));
        page.live = m.live;
        $("shots").tBodies[0].replaceChildren();
        for (const r of m.shots) addShotRow(r);
        showLink(m.link);
        if (m.link.connected) showStatus(m.status);
        showProgress(m.progress);
        queueDraw();
        break;
      case "status":
        showLink(m.link);
        showStatus(m.status);
        break;
      case "link":
        showLink(m.link);
        break;
      case "telemetry":
        onTelemetry(m);
        break;
      case "result":
        onResult(m);
        break;
      case "progress":
        showProgress(m.progress);
        break;
      default:
        break;
    }
  }

  function consoleLost() {
    page.consoleUp = false;
    showLink(null);
  }

  function connect() {
    const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
    page.ws = ws;
    ws.onopen = () => { page.consoleUp = true; page.lastMessageMs = Date.now(); };
    ws.onmessage = onMessage;
    ws.onclose = () => {
      if (page.ws !== ws) return;
      consoleLost();
      setTimeout(connect, 1000);
    };
  }

  // A console that stops talking is lost too (a dead server may leave the socket open).
  setInterval(() => {
    if (page.consoleUp && Date.now() - page.lastMessageMs > CONSOLE_SILENCE_MS) {
      const ws = page.ws;
      consoleLost();
      page.ws = null;
      if (ws) ws.close();
      setTimeout(connect, 1000);
    }
  }, 200);

  document.addEventListener("DOMContentLoaded", () => {
    $("shot-form").addEventListener("submit", fire);
    $("abort").addEventListener("click", abort);
    $("reset").addEventListener("click", askReset);
    $("reset-dialog").addEventListener("close", onResetDialogClose);
    window.addEventListener("resize", queueDraw);
    showLink(null);
    draw();
    connect();
  });
})();
