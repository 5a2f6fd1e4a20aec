// swarmtrace explorer: the behaviour space of a run (issue 37). Hand-written, no library;
// reads the JSON in <script id="data"> and draws SVG.
"use strict";
const DATA = JSON.parse(document.getElementById("data").textContent);
const NS = "http://www.w3.org/2000/svg";
const MAP = 520;
const STOPS = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
  [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]];

function viridis(t) {
  if (!(t >= 0)) t = 0;
  if (t > 1) t = 1;
  const x = t * (STOPS.length - 1), i = Math.min(Math.floor(x), STOPS.length - 2), f = x - i;
  const c = STOPS[i].map((v, k) => Math.round(v + f * (STOPS[i + 1][k] - v)));
  return "rgb(" + c.join(",") + ")";
}
function el(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (parent) parent.appendChild(e);
  return e;
}
function fmt(x, d) { return x === null || x === undefined ? "–" : Number(x).toPrecision(d || 4); }
function pct(x) { return x === null ? "–" : (100 * x).toFixed(1) + " %"; }
function $(id) { return document.getElementById(id); }

// Every generation number of any run, in order: the slider's positions.
const GENS = [...new Set(DATA.runs.flatMap(r => r.gens.map(g => g.g)))].sort((a, b) => a - b);
const state = { gi: GENS.length - 1, colour: "fitness", sel: null, t: 0, timer: null, ttimer: null };

// Per run: the extents of all its aligned points (one frame for every generation) and the
// ranges of the colour scales.
for (const r of DATA.runs) {
  let xs = [], ys = [], fit = [], nov = [];
  for (const g of r.gens) {
    for (const p of g.pop) { xs.push(p[1]); ys.push(p[2]); fit.push(p[3]); if (p[4] !== null) nov.push(p[4]); }
    for (const a of g.arc) { xs.push(a[1]); ys.push(a[2]); }
  }
  const span = (v) => v.length ? [Math.min(...v), Math.max(...v)] : [0, 1];
  const [x0, x1] = span(xs), [y0, y1] = span(ys);
  const half = Math.max(x1 - x0, y1 - y0, 1e-12) * 0.55;
  r.frame = { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, half: half };
  r.range = { fitness: span(fit), novelty: span(nov), entry: [0, Math.max(r.generations - 1, 1)] };
  r.byG = new Map(r.gens.map(g => [g.g, g]));
}

function toScreen(frame, x, y) {
  return [MAP / 2 + (x - frame.cx) / frame.half * (MAP / 2), MAP / 2 - (y - frame.cy) / frame.half * (MAP / 2)];
}
function colourOf(r, v) {
  const [a, b] = r.range[state.colour];
  return v === null ? "#bbb" : viridis(b > a ? (v - a) / (b - a) : 0.5);
}
// The value a point is coloured by: [id, x, y, fitness, novelty, species, post, joinedHere,
// front, crowding] (front and crowding null but under NSGA-II; crowding "inf" at a front's end)
// for population members, [id, x, y, joined, fitness, novelty, species] for the archive.
function popValue(p, g) { return state.colour === "fitness" ? p[3] : state.colour === "novelty" ? p[4] : g; }
function arcValue(a) { return state.colour === "fitness" ? a[4] : state.colour === "novelty" ? a[5] : a[3]; }

function tip(evt, html) {
  const t = $("tip");
  t.innerHTML = html;
  t.style.display = "block";
  t.style.left = (evt.pageX + 14) + "px";
  t.style.top = (evt.pageY + 10) + "px";
}
function untip() { $("tip").style.display = "none"; }

function popTip(r, g, p) {
  const post = p[6] === null ? "– (only the generation's best is post-evaluated)" : fmt(p[6]) + " (the generation's best)";
  return "<b>genome " + p[0] + "</b> · population of generation " + g.g +
    "<br>fitness " + fmt(p[3]) + "<br>post-evaluated fitness " + post +
    "<br>novelty " + fmt(p[4]) + "<br>species " + (p[5] === null ? "– (not kept by NSGA-II's selection)" : p[5]) +
    (p[8] === null || p[8] === undefined ? "" : "<br>NSGA-II front " + p[8] + ", crowding distance " + (p[9] === "inf" ? "∞ (an end of its front)" : fmt(p[9]))) +
    (p[7] ? "<br>joined the archive in this generation" : "") +
    (r.paths[p[0]] ? "" : "<br><i>no paths in this explorer</i>");
}
function arcTip(r, a) {
  return "<b>genome " + a[0] + "</b> · archive member since generation " + a[3] +
    "<br>fitness " + fmt(a[4]) + " (in generation " + a[3] + ")<br>post-evaluated fitness " +
    (a[7] === null ? "–" : fmt(a[7])) + "<br>novelty " + fmt(a[5]) + " (when it joined)<br>species " + (a[6] === null ? "–" : a[6]) +
    (r.paths[a[0]] ? "" : "<br><i>no paths in this explorer</i>");
}

function drawMap(ri) {
  const r = DATA.runs[ri], svg = $("map-" + ri), g = r.byG.get(GENS[state.gi]);
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  el("rect", { x: 0, y: 0, width: MAP, height: MAP, fill: "#fafafa", stroke: "#ccc" }, svg);
  const [ox, oy] = toScreen(r.frame, 0, 0);
  el("line", { x1: 0, y1: oy, x2: MAP, y2: oy, stroke: "#eee" }, svg);
  el("line", { x1: ox, y1: 0, x2: ox, y2: MAP, stroke: "#eee" }, svg);
  if (!r.gens.length) {
    svg.style.display = "none";
    $("variance-" + ri).textContent = "Fitness-only: the run stores no distances to map. Its populations of the generations with kept traces are mapped under the other treatments' measures in \u201cMeasures side by side\u201d below.";
    $("align-" + ri).textContent = "";
    return;
  }
  if (!g) {
    $("variance-" + ri).textContent = "no map of generation " + GENS[state.gi] + " in this run";
    $("align-" + ri).textContent = "";
    svg.dataset.generation = "";
    return;
  }
  svg.dataset.generation = g.g;
  if ($("show-archive").checked) {
    for (const a of g.arc) {
      const [x, y] = toScreen(r.frame, a[1], a[2]);
      const e = el("rect", { x: x - 3.5, y: y - 3.5, width: 7, height: 7, fill: colourOf(r, arcValue(a)),
        stroke: "#333", "stroke-width": 0.8, class: "pt arc" + (r.paths[a[0]] ? "" : " nopath"), "data-id": a[0] }, svg);
      e.addEventListener("mousemove", (evt) => tip(evt, arcTip(r, a)));
      e.addEventListener("mouseleave", untip);
      e.addEventListener("click", () => select(ri, a[0], "archive member since generation " + a[3]));
    }
  }
  if ($("show-pop").checked) {
    for (const p of g.pop) {
      const [x, y] = toScreen(r.frame, p[1], p[2]);
      const e = el("circle", { cx: x, cy: y, r: 4.5, fill: colourOf(r, popValue(p, g.g)),
        stroke: p[7] ? "#000" : "#fff", "stroke-width": p[7] ? 1.6 : 0.6,
        class: "pt pop" + (r.paths[p[0]] ? "" : " nopath"), "data-id": p[0] }, svg);
      e.addEventListener("mousemove", (evt) => tip(evt, popTip(r, g, p)));
      e.addEventListener("mouseleave", untip);
      e.addEventListener("click", () => select(ri, p[0], "population of generation " + g.g));
    }
  }
  if (state.sel && state.sel.run === ri) {
    for (const e of svg.querySelectorAll('[data-id="' + state.sel.id + '"]')) e.setAttribute("class", e.getAttribute("class") + " sel");
  }
  $("variance-" + ri).textContent = "generation " + g.g + ": the two axes hold " + pct(g.share) +
    " of the variance (λ₁ " + fmt(g.l[0]) + ", λ₂ " + fmt(g.l[1]) + " of Σλ₊ " + fmt(g.pos) +
    (g.neg > 0 ? "; negative eigenvalues Σ|λ₋| " + fmt(g.neg) + ", the measure is not Euclidean" : "") + ")" +
    (g.crit === null || g.crit === undefined ? "" : "; criterion on fitness " + fmt(g.crit) + " (below it novelty counts for less: PMCNS keeps 1 % of it, the progressive blend scales it by fitness)");
  $("align-" + ri).textContent = g.shared > 0
    ? "aligned on generation " + g.prev + " by Procrustes over " + g.shared + " shared archive members"
    : (g.prev === null ? "the first map: axes as computed" : "not aligned (fewer than 3 archive members shared with generation " + g.prev + ")");
  if (r.recomputed) $("align-" + ri).textContent += "; distances recomputed from the stored characterisations (this run's distances.parquet files were pruned)";
  const [a, b] = r.range[state.colour];
  $("legend-" + ri).textContent = (state.colour === "entry" ? "generation of entry" : state.colour) + ": " + fmt(a) + " → " + fmt(b);
}

function drawAll() {
  $("gen").value = state.gi;
  $("genlabel").textContent = "generation " + GENS[state.gi] + " (" + (state.gi + 1) + " of " + GENS.length + ")";
  DATA.runs.forEach((_, ri) => drawMap(ri));
}

// The paths of a selected individual.
function decode(b64) {
  const s = atob(b64), n = s.length / 4, out = new Array(n);
  for (let i = 0; i < n; i++) {
    const x = (s.charCodeAt(4 * i) | (s.charCodeAt(4 * i + 1) << 8)) << 16 >> 16;
    const y = (s.charCodeAt(4 * i + 2) | (s.charCodeAt(4 * i + 3) << 8)) << 16 >> 16;
    out[i] = [x, y];
  }
  return out;
}
function select(ri, id, where) {
  state.sel = { run: ri, id: id };
  const r = DATA.runs[ri], p = r.paths[id];
  $("detail-title").textContent = r.label + " · genome " + id + " (" + where + ")";
  const box = $("traj");
  while (box.firstChild) box.removeChild(box.firstChild);
  if (!p) {
    $("detail-source").textContent = "No paths of this individual in this explorer: the traces of generation(s) it was evaluated in were not kept, and it was not among those re-simulated (make the explorer with --resimulate all to re-simulate every individual).";
    $("time").disabled = true;
    drawAll();
    return;
  }
  $("detail-source").textContent = p.src === "r"
    ? "Recorded: " + p.sims.length + " simulations from gen-" + String(p.g).padStart(4, "0") + "/traces.parquet."
    : "Re-simulated: the traces of generation " + p.g + " were not kept, so its " + p.sims.length +
      " simulations were re-run from the stored genome and the generation's condition seeds (the pipeline is deterministic: these are the paths the run simulated).";
  state.paths = p.sims.map(s => ({ n: s.n, s: s.s, d: s.d, robots: s.p.map(decode), svg: null }));
  const steps = Math.max(...p.sims.map(s => s.n));
  $("time").disabled = false;
  $("time").max = steps;
  state.t = steps;
  for (const s of state.paths) {
    const fig = document.createElement("figure");
    s.svg = el("svg", { viewBox: "-60 -60 " + (r.arena + 120) + " " + (r.arena + 120), width: 250, height: 250, class: "sim" }, null);
    fig.appendChild(s.svg);
    const cap = document.createElement("figcaption");
    cap.textContent = "simulation " + (state.paths.indexOf(s) + 1);
    fig.appendChild(cap);
    box.appendChild(fig);
  }
  drawPaths();
  drawAll();
}
function drawPaths() {
  const r = DATA.runs[state.sel.run], A = r.arena, t = state.t;
  $("timelabel").textContent = "t = " + (t * r.dt).toFixed(1) + " s (step " + t + ")";
  $("time").value = t;
  for (const s of state.paths) {
    const svg = s.svg;
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    el("rect", { x: 0, y: 0, width: A, height: A, fill: "#fff", stroke: "#555", "stroke-width": 12 }, svg);
    if (r.station) el("circle", { cx: r.station.x, cy: A - r.station.y, r: r.station.r, fill: "#fde0b0", stroke: "#c80", "stroke-width": 6 }, svg);
    s.robots.forEach((pts, k) => {
      const death = s.d[k];
      // The points up to time t: sample i is at step i·stride, the last of a dead robot at its death.
      const at = (i) => (death >= 0 && i === pts.length - 1) ? death : i * s.s;
      const chunk = Math.max(1, Math.ceil(pts.length / 10));
      for (let i0 = 0; i0 < pts.length - 1; i0 += chunk) {
        const seg = [];
        for (let i = i0; i <= Math.min(i0 + chunk, pts.length - 1) && at(i) <= t; i++) seg.push(pts[i][0] + "," + (A - pts[i][1]));
        if (seg.length < 2) break;
        el("polyline", { points: seg.join(" "), fill: "none", stroke: viridis(at(i0) / Math.max(s.n, 1)), "stroke-width": 14, "stroke-linecap": "round", class: "path" }, svg);
      }
      let last = 0;
      while (last + 1 < pts.length && at(last + 1) <= t) last++;
      const [x, y] = pts[last];
      if (death >= 0 && death <= t) {
        el("path", { d: "M" + (x - 45) + "," + (A - y - 45) + "l90,90m0,-90l-90,90", stroke: "#d00", "stroke-width": 22, class: "death" }, svg);
      } else {
        el("circle", { cx: x, cy: A - y, r: 40, fill: "#222", class: "robot" }, svg);
      }
    });
  }
}

function play(button, getter, setter, max, step, timerKey) {
  if (state[timerKey]) { clearInterval(state[timerKey]); state[timerKey] = null; button.textContent = "▶ play"; return; }
  if (getter() >= max()) setter(0);
  button.textContent = "❚❚ pause";
  state[timerKey] = setInterval(() => {
    const v = getter() + step();
    if (v >= max()) { setter(max()); clearInterval(state[timerKey]); state[timerKey] = null; button.textContent = "▶ play"; return; }
    setter(v);
  }, 120);
}

// Measures side by side (experiment pages).
function drawCompare() {
  const c = DATA.cmp;
  if (!c || !c.mapped.length) return;
  const m = c.mapped[+$("cmp-pop").value], a = +$("cmp-a").value, b = +$("cmp-b").value;
  const r = DATA.runs[m.run], g = r.byG.get(m.g);
  const info = new Map();
  if (g) for (const p of g.pop) info.set(p[0], p);
  const rho = m.rho.find(x => (x[0] === Math.min(a, b) && x[1] === Math.max(a, b)));
  $("cmp-rho").textContent = a === b ? "the same measure" :
    "Spearman ρ of the two measures' distances over the population's " + (m.ids.length * (m.ids.length - 1)) + " off-diagonal cells: " + fmt(rho ? rho[2] : null, 3);
  // B is turned onto A (rotation or reflection, about the centroids) so that the two maps read alike.
  const pa = m.maps[a].xy, pb = alignOnto(m.maps[b].xy, pa);
  [[pa, "cmp-map-a", a], [pb, "cmp-map-b", b]].forEach(([pts, id, k]) => {
    const svg = $(id);
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    el("rect", { x: 0, y: 0, width: MAP, height: MAP, fill: "#fafafa", stroke: "#ccc" }, svg);
    const xs = pts.map(p => p[0]), ys = pts.map(p => p[1]);
    const fr = { cx: (Math.min(...xs) + Math.max(...xs)) / 2, cy: (Math.min(...ys) + Math.max(...ys)) / 2,
      half: Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys), 1e-12) * 0.55 };
    m.ids.forEach((gid, i) => {
      const p = info.get(gid), [x, y] = toScreen(fr, pts[i][0], pts[i][1]);
      const e = el("circle", { cx: x, cy: y, r: 4.5, fill: p ? colourOf(r, popValue(p, m.g)) : "#888", stroke: "#fff", "stroke-width": 0.6, class: "pt cmp", "data-id": gid }, svg);
      e.addEventListener("mousemove", (evt) => { highlight(gid); tip(evt, p ? popTip(r, g, p) : "genome " + gid); });
      e.addEventListener("mouseleave", () => { highlight(null); untip(); });
      e.addEventListener("click", () => select(m.run, gid, "population of generation " + m.g));
    });
    $(id + "-label").textContent = c.measures[k] + ": the axes hold " + pct(m.maps[k].share) + " of the variance";
  });
}
function highlight(id) {
  for (const e of document.querySelectorAll(".cmp")) {
    const on = id !== null && +e.dataset.id === id;
    e.setAttribute("r", on ? 8 : 4.5);
    e.setAttribute("stroke", on ? "#000" : "#fff");
    e.setAttribute("stroke-width", on ? 2 : 0.6);
  }
}
function alignOnto(from, to) {
  const n = from.length, mf = [0, 0], mt = [0, 0];
  for (let i = 0; i < n; i++) { mf[0] += from[i][0] / n; mf[1] += from[i][1] / n; mt[0] += to[i][0] / n; mt[1] += to[i][1] / n; }
  const M = [0, 0, 0, 0];
  for (let i = 0; i < n; i++) {
    const f = [from[i][0] - mf[0], from[i][1] - mf[1]], t = [to[i][0] - mt[0], to[i][1] - mt[1]];
    M[0] += f[0] * t[0]; M[1] += f[0] * t[1]; M[2] += f[1] * t[0]; M[3] += f[1] * t[1];
  }
  const p = M[0] + M[3], q = M[2] - M[1], rr = M[0] - M[3], s = M[1] + M[2];
  const rot = Math.hypot(p, q), refl = Math.hypot(rr, s);
  let Q = [1, 0, 0, 1];
  if (rot >= refl && rot > 0) Q = [p / rot, -q / rot, q / rot, p / rot];
  else if (refl > rot) Q = [rr / refl, s / refl, s / refl, -rr / refl];
  return from.map(f => [(f[0] - mf[0]) * Q[0] + (f[1] - mf[1]) * Q[2], (f[0] - mf[0]) * Q[1] + (f[1] - mf[1]) * Q[3]]);
}

function init() {
  const gen = $("gen");
  gen.max = GENS.length - 1;
  gen.addEventListener("input", () => { state.gi = +gen.value; drawAll(); });
  $("play").addEventListener("click", () => play($("play"), () => state.gi, (v) => { state.gi = v; drawAll(); }, () => GENS.length - 1, () => 1, "timer"));
  for (const e of document.querySelectorAll('input[name="colour"]')) e.addEventListener("change", () => { state.colour = e.value; drawAll(); drawCompare(); });
  $("show-pop").addEventListener("change", drawAll);
  $("show-archive").addEventListener("change", drawAll);
  $("time").addEventListener("input", () => { state.t = +$("time").value; if (state.paths) drawPaths(); });
  $("tplay").addEventListener("click", () => {
    if (!state.paths) return;
    play($("tplay"), () => state.t, (v) => { state.t = v; drawPaths(); }, () => +$("time").max, () => Math.max(1, Math.round(+$("time").max / 60)), "ttimer");
  });
  if (DATA.cmp && DATA.cmp.mapped.length) {
    DATA.cmp.mapped.forEach((m, i) => {
      const o = document.createElement("option");
      o.value = i;
      o.textContent = DATA.runs[m.run].treatment + "'s population, generation " + m.g;
      $("cmp-pop").appendChild(o);
    });
    DATA.cmp.measures.forEach((name, i) => {
      for (const id of ["cmp-a", "cmp-b"]) {
        const o = document.createElement("option");
        o.value = i;
        o.textContent = name;
        $(id).appendChild(o);
      }
    });
    $("cmp-b").value = Math.min(1, DATA.cmp.measures.length - 1);
    for (const id of ["cmp-pop", "cmp-a", "cmp-b"]) $(id).addEventListener("change", drawCompare);
    drawCompare();
  }
  // #g=GEN&run=R&id=ID opens that generation and individual (for links and screenshots).
  const h = new URLSearchParams(location.hash.slice(1));
  if (h.has("g") && GENS.indexOf(+h.get("g")) >= 0) state.gi = GENS.indexOf(+h.get("g"));
  drawAll();
  if (h.has("id")) {
    const ri = +(h.get("run") || 0);
    if (DATA.runs[ri]) select(ri, +h.get("id"), "from the link");
  }
}
init();
