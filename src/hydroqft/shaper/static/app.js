// hydroqft loop shaper: plain JavaScript + SVG, no library, nothing loaded from outside.
"use strict";
(() => {
  const TOKEN = new URLSearchParams(location.search).get("token") || "";
  const NS = "http://www.w3.org/2000/svg";
  const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#ad494a", "#637939",
    "#8c6d31", "#843c39", "#7b4173"];
  const FONT = "system-ui, sans-serif";
  const KINDS = {
    pole: ["w"], zero: ["w"], cpole: ["wn", "zeta"], czero: ["wn", "zeta"],
    leadlag: ["wz", "wp"], notch: ["wn", "zeta_z", "zeta_p"],
  };
  const DEFAULTS = { w: 100, wn: 100, zeta: 0.7, wz: 10, wp: 100, zeta_z: 0.1, zeta_p: 0.7 };
  const S = {
    open: null, G: null, F: null, undo: [], redo: [], res: null, thesisLoop: null,
    view: null, selFreq: 0, boundSpec: "composite", tab: "nichols", inflight: 0,
    evalCount: 0, drag: null, steps: null, band: null, rig: null, sticky: null,
    candidates: [], cursor: null, busyAfterMs: 300, busySeen: 0,
  };
  window.hqft = S;
  const $ = (id) => document.getElementById(id);

  // ------------------------------------------------------------------ requests
  function busy() { document.body.dataset.busy = S.inflight > 0 ? "1" : "0"; }
  async function api(path, body) {
    S.inflight++; busy();
    try {
      const opts = { method: body === undefined ? "GET" : "POST",
        headers: { "X-Hydroqft-Token": TOKEN, "Content-Type": "application/json" } };
      if (body !== undefined) opts.body = JSON.stringify(body);
      const r = await fetch("/api/" + path, opts);
      const j = await r.json();
      if (!r.ok) throw new Error(j.error || ("HTTP " + r.status));
      return j;
    } finally { S.inflight--; busy(); }
  }
  let errTimer = null;
  function showError(msg) {
    const e = $("error");
    e.textContent = msg; e.hidden = false;
    clearTimeout(errTimer);
    errTimer = setTimeout(() => { e.hidden = true; }, 8000);
  }
  // a verdict (auto-shape's) stays on the status line until the next action
  function status(msg) {
    const el = $("status");
    if (S.sticky) { el.textContent = S.sticky.text; el.classList.toggle("bad", !S.sticky.ok); return; }
    el.textContent = msg; el.classList.remove("bad");
  }
  function verdict(text, ok) { S.sticky = { text, ok }; status(text); }

  // ------------------------------------------------------------------ formatting
  const esc = (t) => String(t).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
  function fmt(x, d = 4) {
    if (x === null || x === undefined || !isFinite(x)) return "–";
    return Number(x).toFixed(d);
  }
  function sig(x, n = 4) {
    if (x === null || x === undefined || !isFinite(x)) return "–";
    let s = Number(x).toPrecision(n);
    if (s.includes("e")) return String(Number(s));
    if (s.includes(".")) s = s.replace(/\.?0+$/, "");
    return s;
  }
  const clone = (o) => JSON.parse(JSON.stringify(o));

  // ------------------------------------------------------------------ history and evaluation
  function snapshot() { return JSON.stringify({ G: S.G, F: S.F }); }
  function commit(G, F, before) {
    S.sticky = null;
    S.undo.push(before || snapshot());
    S.redo = [];
    S.G = G; S.F = F;
    afterChange();
  }
  function afterChange() {
    $("undo").disabled = S.undo.length === 0;
    $("redo").disabled = S.redo.length === 0;
    renderEditors();
    refresh();
  }
  function undo() {
    S.sticky = null;
    if (!S.undo.length) return;
    S.redo.push(snapshot());
    const s = JSON.parse(S.undo.pop()); S.G = s.G; S.F = s.F; afterChange();
  }
  function redo() {
    S.sticky = null;
    if (!S.redo.length) return;
    S.undo.push(snapshot());
    const s = JSON.parse(S.redo.pop()); S.G = s.G; S.F = s.F; afterChange();
  }

  let evalBusy = false, evalAgain = false;
  async function refresh() {
    if (evalBusy) { evalAgain = true; return; }
    evalBusy = true;
    try {
      do {
        evalAgain = false;
        const wantThesis = !!S.open.thesis && !S.thesisLoop;
        const timer = setTimeout(() => showBusy(true), S.busyAfterMs);
        let res;
        try { res = await api("evaluate", { G: S.G, F: S.F, thesis: wantThesis }); }
        finally { clearTimeout(timer); showBusy(false); }
        if (res.thesis_loop) S.thesisLoop = res.thesis_loop;
        S.res = res;
        S.evalCount++;
        renderResult();
        const n = S.open.design.n_plants;
        status(res.server_ms > 500 ? `server ${res.server_ms} ms: verifying ${n} plants makes each edit slow (a drag shows the latest finished verification)` : `server ${res.server_ms} ms`);
      } while (evalAgain);
      if (!S.drag) await refreshTab();
    } catch (e) { showError(e.message); }
    finally {
      evalBusy = false;
      document.body.dataset.evals = String(S.evalCount);
    }
  }
  // shown while a verification runs longer than S.busyAfterMs
  function showBusy(on) {
    const b = $("busy");
    if (on) { S.busySeen++; b.textContent = `verifying ${S.open.design.n_plants} plants …`; }
    b.hidden = !on; b.dataset.seen = String(S.busySeen);
  }
  async function refreshTab() {
    try {
      if (S.tab === "bode") V.drawBode();
      if (S.tab === "steps") { S.steps = await api("steps", { G: S.G, F: S.F }); drawSteps(); }
      if (S.tab === "prefilter" && S.open.design.has_tracking) {
        S.band = await api("prefilter", { G: S.G, F: S.F }); drawPrefilter();
      }
      if (S.tab === "closed") drawClosed();
    } catch (e) { showError(e.message); }
  }

  // ------------------------------------------------------------------ svg helpers
  function el(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function text(parent, x, y, s, attrs = {}) {
    const t = el("text", { x, y, "font-family": FONT, "font-size": 11, fill: "#333", ...attrs }, parent);
    t.textContent = s;
    return t;
  }
  function pathFrom(xs, ys, X, Y) {
    let d = "", pen = false;
    for (let i = 0; i < xs.length; i++) {
      const a = xs[i], b = ys[i];
      if (a === null || b === null || !isFinite(a) || !isFinite(b)) { pen = false; continue; }
      d += (pen ? "L" : "M") + X(a).toFixed(1) + "," + Y(b).toFixed(1);
      pen = true;
    }
    return d;
  }
  function clear(svg) { while (svg.firstChild) svg.removeChild(svg.firstChild); }

  function niceTicks(lo, hi, n = 6) {
    const span = hi - lo; if (!(span > 0)) return [lo];
    const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
    const out = []; for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9; v += step) out.push(+v.toFixed(10));
    return out;
  }

  // a generic x-y plot (log x optional) into a box of an svg
  function plot(svg, box, series, opts = {}) {
    const { x, y, w, h } = box;
    const L = x + (opts.ylabel ? 66 : 52), R = x + w - 10, T = y + 20, B = y + h - 30;
    let xs = [], ys = [];
    for (const s of series) {
      s.x.forEach((v, i) => { if (v !== null && s.y[i] !== null && isFinite(s.y[i])) { xs.push(v); ys.push(s.y[i]); } });
    }
    if (!xs.length) { text(svg, L, T + 20, "no data"); return; }
    const lx = (v) => (opts.logx ? Math.log10(v) : v);
    let x0 = Math.min(...xs.map(lx)), x1 = Math.max(...xs.map(lx));
    let y0 = opts.ymin !== undefined ? opts.ymin : Math.min(...ys);
    let y1 = opts.ymax !== undefined ? opts.ymax : Math.max(...ys);
    if (opts.yclip) { y0 = Math.max(y0, opts.yclip[0]); y1 = Math.min(y1, opts.yclip[1]); }
    if (y1 - y0 < 1e-9) { y0 -= 1; y1 += 1; }
    const pad = 0.05 * (y1 - y0); y0 -= pad; y1 += pad;
    if (x1 - x0 < 1e-12) { x0 -= 1; x1 += 1; }
    const X = (v) => L + (lx(v) - x0) / (x1 - x0) * (R - L);
    const Y = (v) => B - (Math.min(Math.max(v, y0 - 10 * (y1 - y0)), y1 + 10 * (y1 - y0)) - y0) / (y1 - y0) * (B - T);
    el("rect", { x: L, y: T, width: R - L, height: B - T, fill: "#fff", stroke: "#999" }, svg);
    const cid = "clip" + Math.random().toString(36).slice(2);
    const cp = el("clipPath", { id: cid }, svg);
    el("rect", { x: L, y: T, width: R - L, height: B - T }, cp);
    if (opts.logx) {
      for (let d = Math.floor(x0); d <= Math.ceil(x1); d++) {
        const v = Math.pow(10, d); if (lx(v) < x0 - 1e-9 || lx(v) > x1 + 1e-9) continue;
        el("line", { x1: X(v), x2: X(v), y1: T, y2: B, stroke: "#eee" }, svg);
        text(svg, X(v) - 8, B + 13, "1e" + d, { "font-size": 10 });
      }
    } else {
      for (const v of niceTicks(x0, x1)) {
        el("line", { x1: X(v), x2: X(v), y1: T, y2: B, stroke: "#eee" }, svg);
        text(svg, X(v) - 8, B + 13, sig(v, 3), { "font-size": 10 });
      }
    }
    for (const v of niceTicks(y0, y1, 5)) {
      el("line", { x1: L, x2: R, y1: Y(v), y2: Y(v), stroke: "#eee" }, svg);
      text(svg, x + (opts.ylabel ? 18 : 4), Y(v) + 4, sig(v, 3), { "font-size": 10 });
    }
    if (opts.ylabel) text(svg, x + 11, (T + B) / 2, opts.ylabel, { "font-size": 11, "text-anchor": "middle", transform: `rotate(-90 ${x + 11} ${(T + B) / 2})`, class: "ylabel" });
    const g = el("g", { "clip-path": `url(#${cid})` }, svg);
    for (const s of series) {
      el("path", { d: pathFrom(s.x, s.y, X, Y), fill: "none", stroke: s.color || "#1f77b4",
        "stroke-width": s.width || 1.4, "stroke-dasharray": s.dash || "none", opacity: s.opacity || 1 }, g);
    }
    if (opts.title) text(svg, L, y + 14, opts.title, { "font-weight": "bold" });
    if (opts.xlabel) text(svg, R - 80, B + 26, opts.xlabel, { "font-size": 10 });
    if (opts.legend) {
      let lxp = R - 10;
      for (const [name, color, dash] of opts.legend.slice().reverse()) {
        const t = text(svg, lxp, y + 14, name, { "text-anchor": "end", "font-size": 10 });
        let tw = 0; try { tw = t.getComputedTextLength(); } catch (e) { tw = 0; }
        const wd = (tw > 0 ? tw : 6 * name.length) + 4; lxp -= wd;
        el("line", { x1: lxp - 14, x2: lxp - 2, y1: y + 10, y2: y + 10, stroke: color, "stroke-width": 2, "stroke-dasharray": dash || "none" }, svg);
        lxp -= 22; void t;
      }
    }
    return { X, Y };
  }

  // ------------------------------------------------------------------ Nichols chart
  const NW = 900, NH = 620, NL = 50, NR = 890, NT = 10, NB = 585;
  function defaultView() {
    const dbs = S.res ? S.res.loop.markers.map((m) => m.db).filter((d) => d !== null && isFinite(d)) : [];
    const hi = Math.min(140, Math.max(60, ...dbs.map((d) => d + 10)));
    const lo = Math.max(-100, Math.min(-40, ...dbs.map((d) => d - 10)));
    return { x0: -360, x1: 0, y0: lo, y1: hi };
  }
  function NX(ph) { const v = S.view; return NL + (ph - v.x0) / (v.x1 - v.x0) * (NR - NL); }
  function NY(db) { const v = S.view; return NB - (db - v.y0) / (v.y1 - v.y0) * (NB - NT); }
  function curveAt(loop, w) {
    // L0 point at frequency w (log interpolation on the curve)
    const om = loop.omega; let i = 1;
    if (w <= om[0]) return [loop.phase[0], loop.db[0]];
    while (i < om.length && om[i] < w) i++;
    if (i >= om.length) return [loop.phase[om.length - 1], loop.db[om.length - 1]];
    const t = (Math.log(w) - Math.log(om[i - 1])) / (Math.log(om[i]) - Math.log(om[i - 1]));
    return [loop.phase[i - 1] + t * (loop.phase[i] - loop.phase[i - 1]), loop.db[i - 1] + t * (loop.db[i] - loop.db[i - 1])];
  }
  function pzMarkers(G) {
    const out = [];
    G.elements.forEach((e, i) => {
      if (e.kind === "pole" || e.kind === "zero") out.push([i, "w", e.kind, Math.abs(e.w)]);
      else if (e.kind === "cpole" || e.kind === "czero" || e.kind === "notch") out.push([i, "wn", e.kind, e.wn]);
      else if (e.kind === "leadlag") { out.push([i, "wz", "zero", e.wz]); out.push([i, "wp", "pole", e.wp]); }
    });
    return out;
  }
  function drawNichols() {
    const svg = $("nichols-svg"); clear(svg);
    if (!S.open) return;
    el("rect", { x: 0, y: 0, width: NW, height: NH, fill: "#fff", class: "bg" }, svg);
    const cp = el("clipPath", { id: "nclip" }, svg);
    el("rect", { x: NL, y: NT, width: NR - NL, height: NB - NT }, cp);
    el("rect", { x: NL, y: NT, width: NR - NL, height: NB - NT, fill: "none", stroke: "#999" }, svg);
    const v = S.view;
    for (const p of niceTicks(v.x0, v.x1, 12)) {
      el("line", { x1: NX(p), x2: NX(p), y1: NT, y2: NB, stroke: "#eee" }, svg);
      text(svg, NX(p) - 10, NB + 14, sig(p, 4), { "font-size": 10 });
    }
    for (const d of niceTicks(v.y0, v.y1, 10)) {
      if (NY(d) < NT + 4) continue;
      el("line", { x1: NL, x2: NR, y1: NY(d), y2: NY(d), stroke: "#eee" }, svg);
      text(svg, 6, NY(d) + 4, sig(d, 4), { "font-size": 10 });
    }
    text(svg, NR - 140, NB + 30, "phase of L0, deg", { "font-size": 11 });
    text(svg, NL + 6, NT + 14, "|L0|, dB", { "font-size": 11 });
    const g = el("g", { "clip-path": "url(#nclip)" }, svg);
    const area = { x0: NL + 2, x1: NR - 2, y0: NT + 18, y1: NB - 2 };
    const legendBox = V.drawCandidatesNichols(svg, g, NX, NY, area);
    const place = V.labelPlacer(area, legendBox ? [legendBox] : []);
    const lbls = el("g", { id: "labels" }, svg);
    const mLabels = [];
    const shifts = [];
    for (let k = Math.floor((v.x0 + 360) / 360) - 1; k <= Math.ceil(v.x1 / 360) + 0; k++) shifts.push(360 * k);
    if ($("show-m").checked) {
      for (const mc of S.open.m_contours) {
        for (const sh of shifts) for (const ln of mc.lines) {
          el("path", { d: pathFrom(ln.map((p) => p[0] + sh), ln.map((p) => p[1]), NX, NY), fill: "none", stroke: "#bbb", "stroke-width": 0.8, "stroke-dasharray": "3,3" }, g);
        }
        const best = mc.lines.reduce((a, b) => (b.length > (a ? a.length : 0) ? b : a), null);
        if (best) mLabels.push([best, mc.db + " dB"]);
      }
    }
    const bounds = S.open.bounds[S.boundSpec];
    bounds.forEach((b, f) => {
      const color = COLORS[f % COLORS.length];
      const wdt = f === S.selFreq ? 2.6 : 1.3;
      const grp = el("g", { class: "bound", "data-f": f }, g);
      let longest = null;
      for (const sh of shifts) for (const ln of b.lines) {
        el("path", { d: pathFrom(ln.map((p) => p[0] + sh), ln.map((p) => p[1]), NX, NY), fill: "none", stroke: color, "stroke-width": wdt }, grp);
        if (sh === 0 && (!longest || ln.length > longest.length)) longest = ln;
      }
      if (longest) {
        const cands = [];
        for (const fr of [0.5, 0.38, 0.62, 0.26, 0.74, 0.14, 0.86, 0.05, 0.95]) {
          const p = longest[Math.floor((longest.length - 1) * fr)];
          for (const sh of shifts) cands.push([NX(p[0] + sh) + 3, NY(p[1]) - 3], [NX(p[0] + sh) + 3, NY(p[1]) + 12]);
        }
        place(lbls, cands, "ω=" + sig(b.omega, 3), { fill: color, "font-size": 10, "font-weight": f === S.selFreq ? "bold" : "normal", "data-kind": "bound" });
      }
    });
    for (const [ln, s] of mLabels) {
      const cands = [];
      for (const fr of [0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 0.05]) {
        const p = ln[Math.floor((ln.length - 1) * fr)];
        for (const sh of shifts) cands.push([NX(p[0] + sh), NY(p[1])]);
      }
      place(lbls, cands, s, { "font-size": 9, fill: "#999", "data-kind": "m" });
    }
    if (S.thesisLoop && $("show-thesis").checked) {
      const t = S.thesisLoop;
      el("path", { d: pathFrom(t.phase, t.db, NX, NY), fill: "none", stroke: "#555", "stroke-width": 1.4, "stroke-dasharray": "6,4", id: "thesis-l0" }, g);
      const cands = [0.55, 0.45, 0.65, 0.35, 0.75].map((fr) => { const k = Math.floor(t.phase.length * fr); return [NX(t.phase[k]) + 4, NY(t.db[k]) + 12]; });
      place(lbls, cands, "thesis " + (S.open.thesis.name || ""), { fill: "#555", "font-size": 10, "data-kind": "thesis" });
    }
    if (!S.res) return;
    const loop = S.res.loop;
    const lg = el("g", { id: "l0-group" }, g);
    el("path", { d: pathFrom(loop.phase, loop.db, NX, NY), fill: "none", stroke: "#0645ad", "stroke-width": 2.2, id: "l0-curve" }, lg);
    // template of the selected frequency at its marker
    const tm = S.open.templates[S.selFreq], mk = loop.markers[S.selFreq];
    if (tm && mk) {
      const color = COLORS[S.selFreq % COLORS.length];
      const tg = el("g", { id: "template" }, lg);
      for (let i = 0; i < tm.dphase.length; i++) {
        el("circle", { cx: NX(mk.phase + tm.dphase[i]), cy: NY(mk.db + tm.ddb[i]), r: 1.6, fill: color, opacity: 0.6 }, tg);
      }
    }
    // pole / zero markers
    for (const [i, param, kind, w] of pzMarkers(S.G)) {
      const [p, d] = curveAt(loop, w);
      const m = el("g", { class: "pzmark", "data-el": i, "data-param": param, cursor: "ew-resize" }, lg);
      el("circle", { cx: NX(p), cy: NY(d), r: 9, fill: "#fff", "fill-opacity": 0.01, stroke: "none" }, m);
      if (kind.includes("pole")) {
        el("path", { d: `M${NX(p) - 5},${NY(d) - 5}L${NX(p) + 5},${NY(d) + 5}M${NX(p) - 5},${NY(d) + 5}L${NX(p) + 5},${NY(d) - 5}`, stroke: "#000", "stroke-width": 2 }, m);
      } else if (kind === "notch") {
        el("rect", { x: NX(p) - 5, y: NY(d) - 5, width: 10, height: 10, fill: "none", stroke: "#000", "stroke-width": 2 }, m);
      } else {
        el("circle", { cx: NX(p), cy: NY(d), r: 5, fill: "none", stroke: "#000", "stroke-width": 2 }, m);
      }
    }
    // design-frequency markers (drag vertically: gain)
    loop.markers.forEach((mk2, f) => {
      const color = COLORS[f % COLORS.length];
      const m = el("circle", { cx: NX(mk2.phase), cy: NY(mk2.db), r: f === S.selFreq ? 7 : 5.5, fill: color, stroke: "#000", "stroke-width": 1, class: "dmark", "data-f": f, cursor: "ns-resize", id: "dmark-" + f }, lg);
      const t = el("title", {}, m); t.textContent = `ω = ${sig(mk2.omega, 4)} rad/s, bound margin ${fmt(mk2.margin_db, 2)} dB (drag: gain)`;
    });
    V.drawCursor(lg, NX, NY);
  }

  function svgPoint(svg, ev) {
    const r = svg.getBoundingClientRect();
    return [(ev.clientX - r.left) * (svg.width.baseVal.value / r.width), (ev.clientY - r.top) * (svg.height.baseVal.value / r.height)];
  }
  function nearestOmega(px, py) {
    const loop = S.res.loop; let best = Infinity, w = null;
    for (let i = 0; i < loop.omega.length; i++) {
      if (loop.phase[i] === null || loop.db[i] === null) continue;
      const dx = NX(loop.phase[i]) - px, dy = NY(loop.db[i]) - py, d = dx * dx + dy * dy;
      if (d < best) { best = d; w = loop.omega[i]; }
    }
    return w;
  }
  function setupNicholsEvents() {
    const svg = $("nichols-svg");
    svg.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const [px, py] = svgPoint(svg, ev), v = S.view;
      const ph = v.x0 + (px - NL) / (NR - NL) * (v.x1 - v.x0), db = v.y1 - (py - NT) / (NB - NT) * (v.y1 - v.y0);
      const k = ev.deltaY > 0 ? 1.15 : 1 / 1.15;
      S.view = { x0: ph + (v.x0 - ph) * k, x1: ph + (v.x1 - ph) * k, y0: db + (v.y0 - db) * k, y1: db + (v.y1 - db) * k };
      drawNichols();
    }, { passive: false });
    svg.addEventListener("pointerdown", (ev) => {
      const [px, py] = svgPoint(svg, ev);
      const dm = ev.target.closest(".dmark"), pz = ev.target.closest(".pzmark");
      const base = { x: px, y: py, moved: false, before: snapshot(), G0: clone(S.G) };
      if (dm) S.drag = { ...base, kind: "gain", f: +dm.dataset.f };
      else if (pz) S.drag = { ...base, kind: "pz", el: +pz.dataset.el, param: pz.dataset.param };
      else S.drag = { ...base, kind: "pan", view: { ...S.view } };
      if (S.drag.kind !== "pan") S.sticky = null;   // an edit ends a shown verdict
      svg.setPointerCapture(ev.pointerId);
      ev.preventDefault();
    });
    svg.addEventListener("pointerleave", () => { if (!S.drag) { V.showCursor(null); V.moveCursor(NX, NY); } });
    svg.addEventListener("pointermove", (ev) => {
      const d = S.drag;
      const [px, py] = svgPoint(svg, ev);
      if (!d) {
        const p = V.nearest(px, py, NX, NY);
        if (p && (!S.cursor || S.cursor.i !== p.i)) { V.showCursor(p); V.moveCursor(NX, NY); }
        return;
      }
      if (Math.abs(px - d.x) + Math.abs(py - d.y) > 2) d.moved = true;
      if (!d.moved) return;
      if (d.kind === "pan") {
        const v = d.view, sx = (v.x1 - v.x0) / (NR - NL), sy = (v.y1 - v.y0) / (NB - NT);
        S.view = { x0: v.x0 - (px - d.x) * sx, x1: v.x1 - (px - d.x) * sx, y0: v.y0 + (py - d.y) * sy, y1: v.y1 + (py - d.y) * sy };
        drawNichols();
      } else if (d.kind === "gain") {
        const ddb = (d.y - py) * (S.view.y1 - S.view.y0) / (NB - NT);
        const lg = $("l0-group"); if (lg) lg.setAttribute("transform", `translate(0,${py - d.y})`);
        S.G = { ...d.G0, gain: d.G0.gain * Math.pow(10, ddb / 20) };
        renderEditors(); refresh();
      } else if (d.kind === "pz") {
        const w = nearestOmega(px, py); if (!w) return;
        const G = clone(d.G0), e = G.elements[d.el];
        const sign = (d.param === "w" && e.w < 0) ? -1 : 1;
        e[d.param] = sign * +Number(w).toPrecision(4);
        S.G = G; renderEditors(); refresh();
      }
    });
    const end = (ev) => {
      const d = S.drag; if (!d) return;
      S.drag = null;
      if (!d.moved) {
        if (d.kind === "gain") { S.selFreq = d.f; $("template-freq").value = String(d.f); drawNichols(); }
        return;
      }
      if (d.kind === "gain" || d.kind === "pz") {
        S.undo.push(d.before); S.redo = [];
        $("undo").disabled = false; $("redo").disabled = true;
        refresh();
      }
      void ev;
    };
    svg.addEventListener("pointerup", end);
    svg.addEventListener("pointercancel", end);
  }

  // ------------------------------------------------------------------ results panel
  function renderResult() {
    const r = S.res, v = r.verification;
    $("G-text").textContent = "G(s) = " + r.G_text;
    $("F-text").textContent = "F(s) = " + r.F_text;
    const ok = v.ok;
    const verdict = $("verdict");
    verdict.className = ok ? "ok" : "fail";
    verdict.textContent = ok ? "all specs met, every closed loop stable"
      : "not met: " + (v.specs.filter((s) => !s.satisfied).map((s) => s.name).join(", ") || "stability");
    const tb = document.querySelector("#margins tbody"); tb.innerHTML = "";
    for (const s of v.specs) {
      const tr = document.createElement("tr");
      tr.className = s.satisfied ? "ok" : "fail"; tr.dataset.spec = s.name;
      const fail = s.failing.count ? `${s.failing.count} pts, ${sig(s.failing.from, 3)}–${sig(s.failing.to, 3)} rad/s` : "none";
      tr.innerHTML = `<td>${s.name}</td><td class="margin" data-value="${s.worst_margin_db === null ? "" : s.worst_margin_db}">${fmt(s.worst_margin_db, 4)}</td><td>${sig(s.worst_frequency, 4)}</td>` +
        required(s) + `<td class="failing">${fail}</td>`;
      tb.appendChild(tr);
    }
    renderSampled(v.sampled);
    const st = v.stability;
    $("stability").innerHTML = `nominal: ${v.nominal_stable ? "stable" : "UNSTABLE"} <span class="small">(${st.nominal})</span><br>family: ` +
      (v.family_stable ? "every closed loop stable" : `<b class="neg">${st.n_unstable} unstable</b> (first: ${st.family_unstable.slice(0, 8).join(", ")})`);
    $("stability").dataset.family = String(v.family_stable);
    $("stability").dataset.nominal = String(v.nominal_stable);
    const fb = document.querySelector("#freq-margins tbody"); fb.innerHTML = "";
    r.loop.markers.forEach((m, f) => {
      const tr = document.createElement("tr");
      const dot = document.createElement("td"); dot.textContent = "●"; dot.style.color = COLORS[f % COLORS.length];
      const w = document.createElement("td"); w.textContent = `ω = ${sig(m.omega, 4)}`;
      const mg = document.createElement("td"); mg.textContent = `${fmt(m.margin_db, 2)} dB`;
      mg.className = m.margin_db >= 0 ? "pos" : "neg";
      tr.append(dot, w, mg); fb.appendChild(tr);
    });
    if (!S.drag) { const lg = $("l0-group"); if (lg) lg.removeAttribute("transform"); }
    V.renderLoopMargins(); V.renderDelayNote();
    if (S.cursor) { const lp = r.loop, i = S.cursor.i; V.showCursor({ ...S.cursor, omega: lp.omega[i], phase: lp.phase[i], db: lp.db[i] }); }
    drawNichols();
    if (S.tab === "closed") drawClosed();
    if (S.tab === "bode") V.drawBode();
  }

  // the required-margin cells of a spec row: informative margin / required (met or not), binding frequency
  function required(s) {
    const met = s.required_margin_met;
    return `<td class="required ${met ? "pos" : "neg"}" data-met="${met}" data-value="${s.informative_margin_db === null ? "" : s.informative_margin_db}">${fmt(s.informative_margin_db, 2)} / ${fmt(s.required_margin_db, 2)} ${met ? "met" : "NOT met"}</td>` +
      `<td class="binding">${sig(s.binding_frequency, 4)}</td>`;
  }

  // the sampled loop (Tustin G x ZOH plants up to Nyquist), or its one-line refusal
  function renderSampled(sv) {
    const box = $("sampled-box");
    box.hidden = !sv;
    if (!sv) return;
    const err = $("sampled-error"), body = $("sampled-body"), warn = $("sampled-warning");
    if (sv.error) {
      err.hidden = false; err.textContent = sv.error; body.hidden = true; warn.hidden = true;
      $("sampled-what").textContent = "";
      return;
    }
    err.hidden = true; err.textContent = ""; body.hidden = false;
    const lp = sv.loop;
    $("sampled-what").textContent = `(${sig(lp.sample_rate_hz, 4)} Hz: Tustin G × ZOH plants up to ${sig(lp.nyquist_rad_s, 4)} rad/s; realizable band ${sig(lp.band_rad_s, 4)} rad/s)`;
    warn.hidden = !sv.warnings.length;
    warn.textContent = sv.warnings.length ? "⚠ " + sv.warnings.join("; ") : "";
    const ok = sv.ok;
    const vd = $("sampled-verdict");
    vd.className = ok ? "ok" : "fail";
    vd.textContent = ok ? "sampled loop: all specs met, every closed loop stable in z"
      : "sampled loop not met: " + ([...sv.specs.filter((s) => !s.satisfied).map((s) => s.name), ...(lp.in_band ? [] : ["realizable band"])].join(", ") || "stability");
    const tb = document.querySelector("#sampled-margins tbody"); tb.innerHTML = "";
    for (const s of sv.specs) {
      const tr = document.createElement("tr");
      tr.className = s.satisfied ? "ok" : "fail"; tr.dataset.spec = s.name;
      tr.innerHTML = `<td>${s.name}</td><td class="margin" data-value="${s.worst_margin_db === null ? "" : s.worst_margin_db}">${fmt(s.worst_margin_db, 4)}</td><td>${sig(s.worst_frequency, 4)}</td>` + required(s);
      tb.appendChild(tr);
    }
    const st = sv.stability, sst = $("sampled-stability");
    sst.innerHTML = `nominal: ${sv.nominal_stable ? "stable" : "UNSTABLE"} in z (max |z| ${fmt(st.nominal_max_abs_z, 4)})<br>family: ` +
      (sv.family_stable ? `every closed loop stable in z (max |z| ${fmt(st.max_abs_z, 4)})` : `<b class="neg">${st.n_unstable} unstable in z</b> (first: ${st.family_unstable.slice(0, 8).join(", ")})`);
    sst.dataset.family = String(sv.family_stable);
  }

  // ------------------------------------------------------------------ editors
  function renderEditor(which) {
    const box = $(which + "-editor"); box.innerHTML = "";
    const C = S[which];
    const row = (cls) => { const d = document.createElement("div"); d.className = "row " + (cls || ""); box.appendChild(d); return d; };
    const num = (parent, id, value, onchange, step = "any", title = "") => {
      const i = document.createElement("input"); i.type = "number"; i.step = step; i.id = id; i.title = title;
      i.value = value; i.addEventListener("change", () => onchange(i.value)); parent.appendChild(i); return i;
    };
    const label = (parent, s) => { const sp = document.createElement("span"); sp.textContent = s; parent.appendChild(sp); return sp; };
    if (which === "F" && !C) {
      const r0 = row(); label(r0, "F = 1 (no prefilter) ");
      const b = document.createElement("button"); b.textContent = "add a prefilter"; b.id = "F-create";
      b.addEventListener("click", () => commit(S.G, { gain: 1, integrators: 0, elements: [{ kind: "pole", w: 10 }] }));
      r0.appendChild(b);
      return;
    }
    const edit = (fn) => { const c = clone(S[which]); fn(c); if (which === "G") commit(c, S.F); else commit(S.G, c); };
    const bad = (s) => { showError(s); renderEditors(); };
    const r1 = row();
    label(r1, "gain");
    num(r1, which + "-gain", +Number(C.gain).toPrecision(8), (s) => { const x = parseFloat(s); if (!isFinite(x) || x === 0) return bad("gain must be a non-zero number"); edit((c) => { c.gain = x; }); }, "any", "gain of the normalized form");
    label(r1, "= ");
    num(r1, which + "-gain-db", (20 * Math.log10(Math.abs(C.gain))).toFixed(3), (s) => { const x = parseFloat(s); if (!isFinite(x)) return bad("gain in dB must be a number"); edit((c) => { c.gain = Math.sign(c.gain) * Math.pow(10, x / 20); }); }, "0.1", "gain in dB");
    label(r1, "dB   integrators");
    num(r1, which + "-int", C.integrators, (s) => { const n = parseInt(s, 10); if (!(n >= -4 && n <= 4)) return bad("integrators must be an integer in [-4, 4]"); edit((c) => { c.integrators = n; }); }, "1");
    if (which === "G") {
      label(r1, "delay");
      num(r1, "G-delay", +(1000 * (C.delay || 0)).toPrecision(8), (s) => { const x = parseFloat(s); if (!(x >= 0 && x <= 1000)) return bad("delay must be in [0, 1000] ms"); edit((c) => { if (x > 0) c.delay = x / 1000; else delete c.delay; }); }, "any", "pure delay e^(-sT), ms");
      label(r1, "ms");
    }
    C.elements.forEach((e, i) => {
      const r = row("el"); r.dataset.el = i;
      const k = document.createElement("span"); k.className = "kind"; k.textContent = e.kind; r.appendChild(k);
      for (const p of KINDS[e.kind]) {
        label(r, p);
        num(r, `${which}-el-${i}-${p}`, e[p], (s) => {
          const x = parseFloat(s);
          if (!isFinite(x) || (p === "wn" && x <= 0) || (p.startsWith("zeta") && x <= -1) || x === 0 && !p.startsWith("zeta")) return bad(`${e.kind} ${p}: give a valid number`);
          edit((c) => { c.elements[i][p] = x; });
        });
      }
      const rm = document.createElement("button"); rm.className = "rm"; rm.textContent = "remove"; rm.id = `${which}-el-${i}-rm`;
      rm.addEventListener("click", () => edit((c) => { c.elements.splice(i, 1); }));
      r.appendChild(rm);
    });
    const ra = row();
    const sel = document.createElement("select"); sel.id = which + "-add-kind";
    for (const k of Object.keys(KINDS)) { const o = document.createElement("option"); o.value = k; o.textContent = k; sel.appendChild(o); }
    ra.appendChild(sel);
    label(ra, "at");
    const wIn = num(ra, which + "-add-w", 100, () => {}, "any", "corner / natural frequency, rad/s");
    label(ra, "rad/s");
    const add = document.createElement("button"); add.textContent = "add"; add.id = which + "-add-btn";
    add.addEventListener("click", () => {
      const w = parseFloat(wIn.value);
      if (!(w > 0)) return bad("give the new factor's frequency in rad/s (> 0)");
      const kind = sel.value, e = { kind };
      for (const p of KINDS[kind]) e[p] = DEFAULTS[p];
      if (kind === "leadlag") { e.wz = w; e.wp = 10 * w; } else if ("w" in e) e.w = w; else e.wn = w;
      edit((c) => { c.elements.push(e); });
    });
    ra.appendChild(add);
    if (which === "F") {
      const rr = document.createElement("button"); rr.textContent = "F = 1"; rr.addEventListener("click", () => commit(S.G, null)); ra.appendChild(rr);
    }
  }
  function renderEditors() { renderEditor("G"); renderEditor("F"); }

  // ------------------------------------------------------------------ other figures
  function drawClosed() {
    const svg = $("closed-svg"); clear(svg);
    el("rect", { x: 0, y: 0, width: 900, height: 620, fill: "#fff" }, svg);
    if (!S.res) return;
    const specs = S.res.verification.specs, n = specs.length;
    const cols = n > 1 ? 2 : 1, rows = Math.ceil(n / cols), w = 900 / cols, h = 620 / rows;
    specs.forEach((s, i) => {
      const p = s.plot, series = [];
      if (!p.omega.length) return;
      series.push({ x: p.omega, y: p.max_db, color: "#1f77b4", width: 1.8 });
      if (p.lower_db) series.push({ x: p.omega, y: p.min_db, color: "#1f77b4", dash: "4,3" });
      series.push({ x: p.omega, y: p.upper_db, color: "#d62728", width: 1.4 });
      if (p.lower_db) series.push({ x: p.omega, y: p.lower_db, color: "#d62728", dash: "4,3" });
      const legend = [["family max", "#1f77b4"], ["bound", "#d62728"]];
      if (p.lower_db) legend.splice(1, 0, ["min", "#1f77b4", "4,3"]);
      const ax = plot(svg, { x: (i % cols) * w, y: Math.floor(i / cols) * h, w, h }, series,
        { logx: true, title: `${s.name}: worst ${fmt(s.worst_margin_db, 2)} dB`, xlabel: "ω, rad/s", yclip: [-120, 80], legend });
      if (ax && s.failing.count) {
        const x0 = (i % cols) * w, yb = Math.floor(i / cols) * h + h - 30;
        p.fail.forEach((bad, j) => {
          if (bad) el("line", { x1: ax.X(p.omega[j]), x2: ax.X(p.omega[j]), y1: yb - 6, y2: yb, stroke: "#d62728", "stroke-width": 2 }, svg);
        });
        text(svg, x0 + 60, yb + 26, `fails at ${s.failing.count} grid points (red)`, { fill: "#d62728", "font-size": 10 });
      }
    });
  }
  function drawSteps() {
    const svg = $("steps-svg"); clear(svg);
    el("rect", { x: 0, y: 0, width: 900, height: 560, fill: "#fff" }, svg);
    const st = S.steps; if (!st) return;
    const series = st.curves.map((c) => ({ x: st.t, y: c, color: "#9ab", width: 0.8 }));
    series.push({ x: st.t, y: st.min, color: "#1f77b4", width: 1.6 }, { x: st.t, y: st.max, color: "#1f77b4", width: 1.6 });
    if (st.tu) series.push({ x: st.t, y: st.tu, color: "#d62728", dash: "5,3" }, { x: st.t, y: st.tl, color: "#d62728", dash: "5,3" });
    plot(svg, { x: 0, y: 0, w: 900, h: 560 }, series, { title: `unit-step responses, ${S.open.design.n_plants} plants (${st.curves.length} drawn, envelope of all)` + (st.n_unstable ? `, ${st.n_unstable} unstable` : ""), xlabel: "t, s", yclip: [-1, 3], legend: [["plants", "#9ab"], ["envelope", "#1f77b4"], ["Tu / Tl", "#d62728", "5,3"]] });
    $("steps-info").textContent = `LTI step responses of F P G/(1 + P G), server ${st.server_ms} ms`;
  }
  function drawPrefilter() {
    const svg = $("prefilter-svg"); clear(svg);
    el("rect", { x: 0, y: 0, width: 900, height: 420, fill: "#fff" }, svg);
    const b = S.band; if (!b) return;
    plot(svg, { x: 0, y: 0, w: 900, h: 420 }, [
      { x: b.omega, y: b.upper_db, color: "#d62728" }, { x: b.omega, y: b.lower_db, color: "#d62728", dash: "4,3" },
      { x: b.omega, y: b.f_db, color: "#1f77b4", width: 2 }],
    { logx: true, title: "allowed |F| band (dB) and |F|", xlabel: "ω, rad/s", yclip: [-80, 40], legend: [["upper", "#d62728"], ["lower", "#d62728", "4,3"], ["|F|", "#1f77b4"]] });
    $("pf-info").textContent = `least margin of |F| in the band: ${fmt(b.worst_margin_db, 3)} dB` + (b.n_infeasible ? `; band empty at ${b.n_infeasible} frequencies` : "");
  }
  function drawRig() {
    const svg = $("rig-svg"); clear(svg);
    el("rect", { x: 0, y: 0, width: 900, height: 520, fill: "#fff" }, svg);
    const r = S.rig; if (!r) return;
    const series = [], legend = [];
    // positions in mm (as the report), forces in N
    const mm = r.runs.length && r.runs.every((run) => run.unit === "m"), k = mm ? 1000 : 1;
    const sc = (a) => (a ? a.map((v) => (v === null ? null : k * v)) : a);
    r.runs.forEach((run, i) => {
      const c = COLORS[i % COLORS.length];
      if (run.envelope) { series.push({ x: run.t, y: sc(run.envelope.lower), color: "#bbb" }, { x: run.t, y: sc(run.envelope.upper), color: "#bbb" }); }
      series.push({ x: run.t, y: sc(run.ref), color: c, dash: "4,3", width: 1 });
      series.push({ x: run.t, y: sc(run.y), color: c, width: 1.8 });
      legend.push([run.label, c]);
    });
    const ylabel = mm ? "position, mm" : (r.runs.every((run) => run.unit === "N") ? "force, N" : "output (N or m)");
    plot(svg, { x: 0, y: 0, w: 900, h: 520 }, series, { title: r.title, xlabel: "t, s", ylabel, legend });
    svg.dataset.unit = mm ? "mm" : "N";
    const rows = r.runs.map((run) => {
      const m = run.metrics;
      const keys = ["rise_time", "settling_time", "overshoot_percent", "steady_state_error", "peak_control_voltage", "envelope_above", "envelope_below", "switches", "rebounds"];
      const scale = (key) => (key === "steady_state_error" && run.unit === "m" ? 1000 : 1);
      return `<tr><td>${run.label}</td>` + keys.map((key) => `<td data-metric="${key}" data-value="${key in m ? m[key] : ""}">${key in m ? sig(scale(key) * m[key], 4) + (key === "steady_state_error" ? (run.unit === "m" ? " mm" : " N") : "") : "–"}</td>`).join("") + "</tr>";
    });
    $("rig-metrics").innerHTML = `<table><thead><tr><th>run</th><th>rise, s</th><th>settling, s</th><th>overshoot, %</th><th>ss error</th><th>max |u|, V</th><th>above env.</th><th>below env.</th><th>switches</th><th>rebounds</th></tr></thead><tbody>${rows.join("")}</tbody></table>`;
  }

  // ------------------------------------------------------------------ downloads
  function download(blob, name) {
    const a = document.createElement("a"); a.href = URL.createObjectURL(blob); a.download = name;
    document.body.appendChild(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 2000);
  }
  function saveFigure(id, fmtName) {
    const svg = $(id), copy = svg.cloneNode(true);
    copy.setAttribute("xmlns", NS);
    const src = new XMLSerializer().serializeToString(copy);
    const name = `${S.open.design.name}_${id.replace("-svg", "")}`;
    const blob = new Blob([src], { type: "image/svg+xml" });
    if (fmtName === "svg") return download(blob, name + ".svg");
    const img = new Image(), url = URL.createObjectURL(blob);
    img.onload = () => {
      const c = document.createElement("canvas"); c.width = svg.width.baseVal.value * 2; c.height = svg.height.baseVal.value * 2;
      const ctx = c.getContext("2d"); ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, c.width, c.height); ctx.scale(2, 2); ctx.drawImage(img, 0, 0);
      URL.revokeObjectURL(url);
      c.toBlob((b) => download(b, name + ".png"), "image/png");
    };
    img.src = url;
  }

  // ------------------------------------------------------------------ actions
  let pollTimer = null;
  async function autoshape() {
    try {
      S.sticky = null;
      const st = await api("autoshape", { G: S.G, F: S.F });
      $("autoshape-cancel").hidden = false; $("autoshape-progress").hidden = false; $("autoshape").disabled = true;
      S.autoshapeBefore = snapshot();
      showJob(st);
      pollTimer = setInterval(poll, 400);
    } catch (e) { showError(e.message); }
  }
  function showJob(st) {
    $("autoshape-progress").value = st.total ? st.done / st.total : 0;
    status(`auto-shape ${st.state}: ${st.done}/${st.total} chunks, ${st.elapsed_s} s`);
  }
  async function poll() {
    try {
      const st = await api("autoshape"); showJob(st);
      if (st.state === "running") return;
      clearInterval(pollTimer);
      $("autoshape-cancel").hidden = true; $("autoshape-progress").hidden = true; $("autoshape").disabled = false;
      if (st.state === "failed") return showError(st.error);
      if (st.result) {
        commit(st.result.controller, S.F, S.autoshapeBefore);
        verdict(`auto-shape ${st.state}: ${st.result.message}`, !!st.result.passes);
      }
    } catch (e) { clearInterval(pollTimer); showError(e.message); }
  }
  // design through the rig (rigjob.py): one button that starts and cancels, one status line
  let rigTimer = null;
  async function rigDesign() {
    try {
      if (rigTimer !== null) return showRigDesign(await api("rigdesign/cancel", {}));
      const st = await api("rigdesign", { scenario: $("rig-scenario").value });
      $("rigdesign").textContent = "Cancel rig design";
      showRigDesign(st);
      rigTimer = setInterval(pollRigDesign, 1000);
    } catch (e) { showError(e.message); }
  }
  function showRigDesign(st) {
    const pct = (x) => (x === null || x === undefined ? "–" : (100 * x).toFixed(0) + " %");
    const rounds = (st.rounds || []).map((r) => `round ${r.round}: pass ${pct(r.pass_rate)} of ${r.samples}, worst-case ratio ${sig(r.worst_case_limit_ratio, 3)}, mean settling ${sig(r.mean_settling_time, 3)} s`).join("; ");
    const e = $("rigdesign-status");
    e.hidden = false; e.dataset.state = st.state;
    e.textContent = `rig design (${st.scenario} on ${st.rig} at ${sig(st.sample_rate_hz, 4)} Hz over box ${st.box}) ${st.state}: ${st.done}/${st.total} rounds, ${st.elapsed_s} s` + (rounds ? ` · ${rounds}` : "") + (st.result ? ` · ${st.result.message}` : "");
  }
  async function pollRigDesign() {
    try {
      const st = await api("rigdesign"); showRigDesign(st);
      if (st.state === "running") return;
      clearInterval(rigTimer); rigTimer = null;
      $("rigdesign").textContent = "Design on rig";
      if (st.state === "failed") return showError(st.error);
      if (st.result) commit(st.result.G, st.result.F);
    } catch (e) { clearInterval(rigTimer); rigTimer = null; $("rigdesign").textContent = "Design on rig"; showError(e.message); }
  }
  async function runRig() {
    $("rig-status").textContent = "running ...";
    try {
      S.rig = await api("rig", { G: S.G, F: S.F, scenario: $("rig-scenario").value });
      drawRig();
      $("rig-status").textContent = `${S.rig.scenario} on ${S.rig.rig} (${sig(S.rig.sample_rate_hz, 4)} Hz): done (server ${S.rig.server_ms} ms)`;
    } catch (e) { $("rig-status").textContent = "failed"; showError(e.message); }
  }
  async function runSweep() {
    $("sweep-result").textContent = "sweeping ...";
    try {
      const r = await api("sweep", { G: S.G, F: S.F, scenario: $("rig-scenario").value, samples: parseInt($("sweep-n").value, 10) });
      const failed = Object.entries(r.failed_checks).map(([k, v]) => `${k}: ${v}`).join(", ");
      $("sweep-result").innerHTML = `LHS sweep on ${esc(r.rig)} over box ${esc(r.box)}: <b id="pass-rate" data-value="${r.pass_rate}">${r.passed}/${r.samples} passed (${(100 * r.pass_rate).toFixed(0)} %)</b>` + (failed ? `; failed checks: ${failed}` : "") + ` <span class="small">(server ${r.server_ms} ms)</span>`;
    } catch (e) { $("sweep-result").textContent = "failed"; showError(e.message); }
  }
  async function save() {
    $("save-status").textContent = "saving ...";
    try {
      const r = await api("save", { G: S.G, F: S.F, path: $("save-path").value });
      $("save-status").textContent = `saved ${r.path} and ${r.controllers_path}`; $("save-status").dataset.path = r.path;
      $("save-status").dataset.controllers = r.controllers_path;
    } catch (e) { $("save-status").textContent = "not saved"; showError(e.message); }
  }
  async function exportC() {
    $("export-status").textContent = "exporting ...";
    try {
      const r = await api("export_c", { G: S.G, F: S.F, folder: $("export-folder").value });
      $("export-status").textContent = `wrote ${r.files.join(", ")} (${sig(r.sample_rate_hz, 4)} Hz)`;
    } catch (e) { $("export-status").textContent = "not exported"; showError(e.message); }
  }
  async function fitPrefilter() {
    try {
      const r = await api("fit_prefilter", { G: S.G, structure: $("pf-structure").value });
      commit(S.G, r.F);
      $("pf-info").textContent = `fit ${r.feasible ? "inside the band" : "misses the band"} (least margin ${fmt(r.worst_margin_db, 3)} dB)`;
    } catch (e) { showError(e.message); }
  }
  // the rig every rig run, sweep, rig design and export uses (rig.py), and what replaces it
  function showRig(o) {
    const rig = o.rig, line = $("rig-line");
    line.textContent = rig.summary;
    line.dataset.rig = rig.label; line.dataset.rate = String(rig.sample_rate_hz);
    line.dataset.plants = String(o.design.n_plants);
    const ul = $("overrides");
    ul.replaceChildren(...rig.overrides.map((t) => { const li = document.createElement("li"); li.textContent = "replaces the rig: " + t; return li; }));
    ul.hidden = rig.overrides.length === 0;
    $("export-rate").textContent = `${sig(rig.sample_rate_hz, 4)} Hz, u_max ${sig(rig.u_max_v, 4)} V (${rig.label})`;
    showRigBox(o);
  }
  function showRigBox(o) {
    const label = o.rig.scenario_boxes[$("rig-scenario").value], b = o.rig.boxes[label];
    const e = $("rig-box");
    e.textContent = `rig ${o.rig.label} at ${sig(o.rig.sample_rate_hz, 4)} Hz; sweep box ${label}` + (b.name !== label ? ` (${b.name})` : "") + `: ${b.text}`;
    e.dataset.box = label;
  }
  function selectTab(name) {
    S.tab = name;
    document.querySelectorAll("#tabs button").forEach((b) => b.classList.toggle("active", b.dataset.tab === name));
    document.querySelectorAll(".tab").forEach((t) => { t.hidden = t.id !== "tab-" + name; });
    refreshTab();
  }

  // ------------------------------------------------------------------ start
  async function start() {
    try {
      const o = await api("open");
      S.open = o;
      S.view = defaultView();
      document.title = `${o.design.name}: hydroqft loop shaper`;
      $("title").textContent = o.design.name;
      $("subtitle").textContent = `${o.design.n_plants} plants, ${o.design.omega.length} design frequencies, ${o.design.loop} loop` + (o.design.description ? ` · ${o.design.description}` : "");
      const bs = $("bound-spec");
      for (const k of Object.keys(o.bounds)) { const op = document.createElement("option"); op.value = k; op.textContent = k === "composite" ? "all specs (composite)" : k; bs.appendChild(op); }
      const tf = $("template-freq");
      o.design.omega.forEach((w, f) => { const op = document.createElement("option"); op.value = String(f); op.textContent = sig(w, 4) + " rad/s"; tf.appendChild(op); });
      S.selFreq = Math.min(7, o.design.omega.length - 1); tf.value = String(S.selFreq);
      const rs = $("rig-scenario");
      for (const s of o.scenarios) { const op = document.createElement("option"); op.value = s; op.textContent = s; rs.appendChild(op); }
      rs.value = o.default_scenario;
      showRig(o);
      rs.addEventListener("change", () => showRigBox(o));
      const ps = $("pf-structure");
      for (const s of o.design.prefilter_structures) { const op = document.createElement("option"); op.value = s; op.textContent = s; ps.appendChild(op); }
      ps.value = o.design.prefilter_structure;
      $("save-path").value = o.save_path;
      $("use-thesis").disabled = !o.thesis;
      $("use-thesis").hidden = !o.thesis;
      $("show-thesis-label").hidden = !o.thesis;
      if (!o.thesis) $("show-thesis").checked = false;
      const sn = $("start-note"); sn.textContent = o.start_note || ""; sn.hidden = !o.start_note;
      S.G = o.initial.G; S.F = o.initial.F;
      renderEditors();
      await refresh();
      S.view = defaultView(); drawNichols();
    } catch (e) { showError(e.message); }
  }
  function wire() {
    $("undo").addEventListener("click", undo);
    $("redo").addEventListener("click", redo);
    document.addEventListener("keydown", (ev) => {
      if (ev.target.tagName === "INPUT") return;
      if ((ev.ctrlKey || ev.metaKey) && ev.key === "z") { ev.preventDefault(); undo(); }
      if ((ev.ctrlKey || ev.metaKey) && ev.key === "y") { ev.preventDefault(); redo(); }
    });
    $("use-thesis").addEventListener("click", () => { if (S.open.thesis) commit(clone(S.open.thesis.G), clone(S.open.thesis.F)); });
    $("show-thesis").addEventListener("change", drawNichols);
    $("show-m").addEventListener("change", drawNichols);
    $("bound-spec").addEventListener("change", (e) => { S.boundSpec = e.target.value; drawNichols(); });
    $("template-freq").addEventListener("change", (e) => { S.selFreq = +e.target.value; drawNichols(); });
    $("zoom-reset").addEventListener("click", () => { S.view = defaultView(); drawNichols(); });
    $("autoshape").addEventListener("click", autoshape);
    $("autoshape-cancel").addEventListener("click", async () => { try { showJob(await api("autoshape/cancel", {})); } catch (e) { showError(e.message); } });
    $("rig-run").addEventListener("click", runRig);
    $("rigdesign").addEventListener("click", rigDesign);
    $("sweep-run").addEventListener("click", runSweep);
    $("save-btn").addEventListener("click", save);
    $("export-btn").addEventListener("click", exportC);
    $("pf-fit").addEventListener("click", fitPrefilter);
    $("pf-none").addEventListener("click", () => commit(S.G, null));
    document.querySelectorAll("#tabs button").forEach((b) => b.addEventListener("click", () => selectTab(b.dataset.tab)));
    document.querySelectorAll("button.dl").forEach((b) => b.addEventListener("click", () => saveFigure(b.dataset.fig, b.dataset.fmt)));
    setupNicholsEvents();
    $("cand-store").addEventListener("click", V.storeCandidate);
  }
  const V = window.hqftViews({ S, $, el, text, plot, sig, fmt, clear, esc, pathFrom, commit: (G, F) => commit(G, F),
    redraw: () => { drawNichols(); if (S.tab === "bode") V.drawBode(); } });
  wire();
  start();
})();
