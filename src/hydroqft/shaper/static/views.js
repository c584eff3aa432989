// hydroqft loop shaper, the lpshape views: Bode, margins readout, cursor readout, stored
// candidate loops, the delay note and label placement without overprinting.
// app.js calls window.hqftViews(lib) once with its drawing helpers and state.
"use strict";
window.hqftViews = (lib) => {
  const { S, $, el, text, plot, sig, fmt, clear, esc } = lib;
  const CAND_COLORS = ["#e6550d", "#31a354", "#756bb1", "#c51b8a", "#3182bd", "#8c6d31", "#636363", "#17becf"];
  const CAND_DASH = "7,4";

  // ---------------------------------------------------------------- labels
  // place(parent, candidates [[x, y]...], string, attrs): the first candidate whose box
  // lies inside the area and overlaps no label placed before; null where none fits
  function labelPlacer(area, reserved = []) {
    const boxes = reserved.slice();
    return function place(parent, cands, s, attrs) {
      const t = text(parent, 0, 0, s, { ...attrs, class: "lbl" });
      let w;
      try { w = t.getComputedTextLength(); } catch (e) { w = 0; }
      if (!(w > 0)) w = 0.62 * (attrs["font-size"] || 11) * s.length;
      const h = (attrs["font-size"] || 11) + 1;
      for (const [x, y] of cands) {
        const b = { x0: x - 1, x1: x + w + 1, y0: y - h + 1, y1: y + 3 };
        if (b.x0 < area.x0 || b.x1 > area.x1 || b.y0 < area.y0 || b.y1 > area.y1) continue;
        if (boxes.some((o) => b.x0 < o.x1 && o.x0 < b.x1 && b.y0 < o.y1 && o.y0 < b.y1)) continue;
        boxes.push(b);
        t.setAttribute("x", x.toFixed(1)); t.setAttribute("y", y.toFixed(1));
        return t;
      }
      t.remove();
      return null;
    };
  }

  // ---------------------------------------------------------------- candidates
  function storeCandidate() {
    if (!S.res) return;
    const n = S.candSerial = (S.candSerial || 0) + 1;
    const lp = S.res.loop;
    S.candidates.push({ name: `candidate ${n}`, color: CAND_COLORS[(n - 1) % CAND_COLORS.length], shown: true,
      G: JSON.parse(JSON.stringify(S.G)), F: S.F ? JSON.parse(JSON.stringify(S.F)) : null,
      loop: { omega: lp.omega, phase: lp.phase, db: lp.db, controller: lp.controller },
      margins: S.res.margins });
    renderCandidates(); lib.redraw();
  }
  function renderCandidates() {
    const box = $("cand-list"); box.innerHTML = "";
    S.candidates.forEach((c, i) => {
      const row = document.createElement("div"); row.className = "cand-row"; row.dataset.cand = String(i);
      const cb = document.createElement("input"); cb.type = "checkbox"; cb.checked = c.shown; cb.id = `cand-show-${i}`;
      cb.addEventListener("change", () => { c.shown = cb.checked; lib.redraw(); });
      const sw = document.createElement("span"); sw.className = "swatch"; sw.style.borderTopColor = c.color;
      const lb = document.createElement("label"); lb.htmlFor = cb.id; lb.textContent = c.name;
      const pm = c.margins.continuous.phase_margin_deg, gm = c.margins.continuous.gain_margin_db;
      const info = document.createElement("span"); info.className = "small";
      info.textContent = ` PM ${fmt(pm, 1)}°, GM ${fmt(gm, 1)} dB`;
      const load = document.createElement("button"); load.textContent = "load"; load.id = `cand-load-${i}`;
      load.addEventListener("click", () => lib.commit(JSON.parse(JSON.stringify(c.G)), c.F ? JSON.parse(JSON.stringify(c.F)) : null));
      const rm = document.createElement("button"); rm.textContent = "remove"; rm.className = "rm"; rm.id = `cand-rm-${i}`;
      rm.addEventListener("click", () => { S.candidates.splice(i, 1); renderCandidates(); lib.redraw(); });
      row.append(cb, sw, lb, info, load, rm); box.appendChild(row);
    });
  }
  // dashed candidate loops on the Nichols chart (in group g) and their legend
  function drawCandidatesNichols(svg, g, NX, NY, area) {
    const shown = S.candidates.map((c, i) => [c, i]).filter(([c]) => c.shown);
    for (const [c, i] of shown) {
      el("path", { d: lib.pathFrom(c.loop.phase, c.loop.db, NX, NY), fill: "none", stroke: c.color, "stroke-width": 1.6,
        "stroke-dasharray": CAND_DASH, class: "cand", "data-cand": i }, g);
    }
    if (!shown.length) return null;
    const rows = [["L0 (current G)", "#0645ad", "none"], ...shown.map(([c]) => [c.name, c.color, CAND_DASH])];
    const w = 150, h = 16 * rows.length + 6, x = area.x1 - w - 6, y = area.y0 + 6;
    const lg = el("g", { id: "cand-legend" }, svg);
    el("rect", { x, y, width: w, height: h, fill: "#fff", "fill-opacity": 0.9, stroke: "#bbb" }, lg);
    rows.forEach(([name, color, dash], k) => {
      const yy = y + 14 + 16 * k;
      el("line", { x1: x + 6, x2: x + 30, y1: yy - 4, y2: yy - 4, stroke: color, "stroke-width": 2, "stroke-dasharray": dash }, lg);
      text(lg, x + 36, yy, name, { "font-size": 10, class: "legend-entry", "data-color": color });
    });
    return { x0: x, x1: x + w, y0: y, y1: y + h };
  }

  // ---------------------------------------------------------------- Bode
  function drawBode() {
    const svg = $("bode-svg"); clear(svg);
    el("rect", { x: 0, y: 0, width: 900, height: 620, fill: "#fff" }, svg);
    if (!S.res) return;
    const lp = S.res.loop, c = lp.controller, shown = S.candidates.filter((k) => k.shown);
    const mag = [{ x: lp.omega, y: lp.db, color: "#0645ad", width: 2.2 }, { x: lp.omega, y: c.db, color: "#ff7f0e", width: 1.5 }];
    const ph = [{ x: lp.omega, y: lp.phase, color: "#0645ad", width: 2.2 }, { x: lp.omega, y: c.phase, color: "#ff7f0e", width: 1.5 }];
    for (const k of shown) {
      mag.push({ x: k.loop.omega, y: k.loop.db, color: k.color, dash: CAND_DASH });
      ph.push({ x: k.loop.omega, y: k.loop.phase, color: k.color, dash: CAND_DASH });
    }
    const legend = [["L0 = P0 G", "#0645ad"], ["G", "#ff7f0e"], ...shown.map((k) => [k.name, k.color, CAND_DASH])];
    const top = plot(svg, { x: 0, y: 0, w: 900, h: 320 }, mag, { logx: true, title: "Bode: |L0| and |G|", ylabel: "magnitude, dB", yclip: [-160, 160], legend });
    const bot = plot(svg, { x: 0, y: 310, w: 900, h: 310 }, ph, { logx: true, title: "phase of L0 and G", ylabel: "phase, deg", xlabel: "ω, rad/s", yclip: [-1080, 360] });
    const m = S.res.margins.continuous;
    const mark = (ax, w, label, y0, y1, id) => {
      if (!ax || !(w > 0)) return;
      el("line", { x1: ax.X(w), x2: ax.X(w), y1: y0, y2: y1, stroke: "#d62728", "stroke-dasharray": "2,3", class: "xover", id }, svg);
      text(svg, ax.X(w) + 3, y0 + 12, label, { fill: "#d62728", "font-size": 10 });
    };
    mark(top, m.gain_crossover, `ωc ${sig(m.gain_crossover, 4)}`, 20, 290, "bode-wc");
    mark(bot, m.phase_crossover, `ω180 ${sig(m.phase_crossover, 4)}`, 330, 590, "bode-w180");
  }

  // ---------------------------------------------------------------- readouts
  function renderLoopMargins() {
    const m = S.res.margins, rows = [["continuous", m.continuous], ["sampled", m.sampled]].filter((r) => r[1]);
    const cell = (v, d) => (v === null || v === undefined ? "none" : fmt(v, d));
    const list = (a) => (a.length ? a.slice(0, 6).map((w) => sig(w, 4)).join(", ") + (a.length > 6 ? `, … (${a.length} in all)` : "") : "none");
    $("loop-margins").innerHTML = `<table><thead><tr><th>nominal loop</th><th>GM, dB</th><th>ω180, rad/s</th><th>PM, deg</th><th>ωc, rad/s</th></tr></thead><tbody>` +
      rows.map(([name, r]) => `<tr data-loop="${name}" data-gm="${r.gain_margin_db ?? ""}" data-wpc="${r.phase_crossover ?? ""}" data-pm="${r.phase_margin_deg ?? ""}" data-wgc="${r.gain_crossover ?? ""}">` +
        `<td>${name}</td><td>${cell(r.gain_margin_db, 2)}</td><td>${cell(r.phase_crossover, 4)}</td><td>${cell(r.phase_margin_deg, 2)}</td><td>${cell(r.gain_crossover, 4)}</td></tr>` +
        `<tr class="small"><td></td><td colspan="4">gain crossovers: ${list(r.gain_crossovers)} rad/s; phase crossovers: ${list(r.phase_crossovers)} rad/s</td></tr>`).join("") +
      "</tbody></table>";
  }
  function renderDelayNote() {
    const d = S.res.delay, e = $("delay-note");
    e.hidden = !d;
    if (!d) { e.textContent = ""; return; }
    const acc = d.accurate_to >= d.omega_top ? `within ${fmt(d.max_error_deg, 2)}° of −ωT up to ${sig(d.omega_top, 4)} rad/s`
      : `within 1° only up to ${sig(d.accurate_to, 4)} rad/s (${fmt(d.max_error_deg, 1)}° at ${sig(d.omega_top, 4)} rad/s)`;
    const rig = d.rig_samples ? `${d.rig_samples} sample${d.rig_samples > 1 ? "s" : ""} (z^-${d.rig_samples}, ${sig(1000 * d.rig_samples / d.sample_rate_hz, 4)} ms)`
      : "no delay (under half a sample)";
    e.innerHTML = `delay ${esc(sig(1000 * d.delay_s, 4))} ms: exact in L0, the Nichols chart, the Bode view, the margins and the sampled verification; ` +
      `the continuous verification, step responses and prefilter band use its Padé approximant of order ${d.pade_order} (${acc}). ` +
      `<b>The rig has no continuous delay</b>: it runs ${rig} at ${sig(d.sample_rate_hz, 4)} Hz. Save writes it as [loop] delay; the controllers file and the C export carry G without it.`;
    e.dataset.order = String(d.pade_order); e.dataset.rigSamples = String(d.rig_samples);
  }

  // ---------------------------------------------------------------- cursor
  function nearest(px, py, NX, NY) {
    const lp = S.res && S.res.loop; if (!lp) return null;
    let best = Infinity, k = -1;
    for (let i = 0; i < lp.omega.length; i++) {
      if (lp.phase[i] === null || lp.db[i] === null) continue;
      const dx = NX(lp.phase[i]) - px, dy = NY(lp.db[i]) - py, d = dx * dx + dy * dy;
      if (d < best) { best = d; k = i; }
    }
    return k < 0 ? null : { i: k, omega: lp.omega[k], phase: lp.phase[k], db: lp.db[k], dist: Math.sqrt(best) };
  }
  function showCursor(p) {
    S.cursor = p;
    const r = $("cursor-readout");
    if (!p) { r.textContent = "cursor: move the mouse over the chart"; r.dataset.omega = ""; return; }
    r.textContent = `cursor on L0: phase ${fmt(p.phase, 2)} deg, gain ${fmt(p.db, 2)} dB, ω ${sig(p.omega, 5)} rad/s`;
    r.dataset.omega = String(p.omega); r.dataset.phase = String(p.phase); r.dataset.db = String(p.db);
  }
  function drawCursor(g, NX, NY) {
    const p = S.cursor; if (!p) return;
    el("circle", { cx: NX(p.phase), cy: NY(p.db), r: 4.5, fill: "none", stroke: "#d62728", "stroke-width": 1.8, id: "cursor-dot", "pointer-events": "none" }, g);
  }
  // the cursor's dot moved without redrawing the chart
  function moveCursor(NX, NY) {
    const old = $("cursor-dot"); if (old) old.remove();
    const g = $("l0-group"); if (g) drawCursor(g, NX, NY);
  }

  return { labelPlacer, storeCandidate, renderCandidates, drawCandidatesNichols, drawBode, renderLoopMargins,
    renderDelayNote, nearest, showCursor, drawCursor, moveCursor };
};
