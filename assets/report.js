// The ctp solution page: draws CTP_DATA (written by `ctp plot --html`)
// with plotly.js. Lengths in the scene are km; times s; angles deg.
(function () {
  "use strict";
  const D = CTP_DATA;
  const root = document.getElementById("ctp-report");
  const THREAT = "#d62728", ZONE = "#505050", TARGET = "#aa003c", LIMIT = "#3c3c3c", USER = "#006e5a";
  const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"];
  const CONFIG = { displaylogo: false, responsive: true };
  let drawn = 0;

  function el(tag, attrs, text) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function section(title, note) {
    const s = el("section");
    s.appendChild(el("h2", {}, title));
    if (note) s.appendChild(el("p", { class: "note" }, note));
    root.appendChild(s);
    return s;
  }
  function plotDiv(parent, cls) {
    const d = el("div", { class: cls || "plot" });
    parent.appendChild(d);
    return d;
  }
  function draw(div, traces, layout) {
    Plotly.newPlot(div, traces, layout, CONFIG);
    drawn += 1;
  }
  function fmt(x, d) {
    return x === null || x === undefined ? "–" : Number(x).toFixed(d);
  }

  // ------------------------------------------------------------ 3-D scene
  function ring(c, r, z, n) {
    const x = [], y = [], zz = [];
    for (let i = 0; i <= n; i++) {
      const a = (2 * Math.PI * i) / n;
      x.push(c[0] + r * Math.cos(a));
      y.push(c[1] + r * Math.sin(a));
      zz.push(z);
    }
    return [x, y, zz];
  }
  function hemisphere(t) {
    const n = 36, m = 12, x = [], y = [], z = [];
    for (let k = 0; k <= m; k++) {
      const phi = (Math.PI / 2) * (k / m);
      const rx = [], ry = [], rz = [];
      for (let i = 0; i <= n; i++) {
        const a = (2 * Math.PI * i) / n;
        rx.push(t.c[0] + t.r * Math.cos(phi) * Math.cos(a));
        ry.push(t.c[1] + t.r * Math.cos(phi) * Math.sin(a));
        rz.push(Math.max(0, t.c[2] + t.r * Math.sin(phi)));
      }
      x.push(rx); y.push(ry); z.push(rz);
    }
    return {
      type: "surface", x: x, y: y, z: z, name: "threat " + t.name, showscale: false, opacity: 0.35,
      colorscale: [[0, THREAT], [1, THREAT]], hovertemplate: "threat " + t.name + "<extra></extra>",
    };
  }
  function cylinder(zn, top) {
    const n = 36, x = [], y = [], z = [];
    for (const h of [0, top]) {
      const [rx, ry] = ring(zn.c, zn.r, h, n);
      x.push(rx); y.push(ry); z.push(rx.map(() => h));
    }
    return {
      type: "surface", x: x, y: y, z: z, name: "no-fly " + zn.name, showscale: false, opacity: 0.25,
      colorscale: [[0, ZONE], [1, ZONE]], hovertemplate: "no-fly zone " + zn.name + "<extra></extra>",
    };
  }
  function box(a, colr) {
    const [cx, cy, ch] = a.c, [dx, dy, dh] = a.hw;
    const x = [], y = [], z = [];
    const P = (sx, sy, sh) => { x.push(cx + sx * dx); y.push(cy + sy * dy); z.push(ch + sh * dh); };
    for (const sh of [-1, 1]) {
      P(-1, -1, sh); P(1, -1, sh); P(1, 1, sh); P(-1, 1, sh); P(-1, -1, sh);
      x.push(null); y.push(null); z.push(null);
    }
    for (const [sx, sy] of [[-1, -1], [1, -1], [1, 1], [-1, 1]]) {
      P(sx, sy, -1); P(sx, sy, 1); x.push(null); y.push(null); z.push(null);
    }
    return {
      type: "scatter3d", mode: "lines", x: x, y: y, z: z, name: "AAR box " + a.name,
      line: { color: colr, width: 3 }, hovertemplate: "AAR box " + a.name + "<extra></extra>",
    };
  }
  function scene3d() {
    const s = section("3-D view", "Drag to rotate, scroll to zoom; hover a trajectory for time, speed, altitude and margins (nearest obstacle boundary, nearest aircraft).");
    const sc = D.scene;
    let top = 0.5;
    for (const v of D.vehicles) for (const h of v.h) if (h !== null) top = Math.max(top, h);
    for (const t of sc.threats) top = Math.max(top, t.c[2] + t.r);
    top *= 1.08;
    const traces = [];
    for (const t of sc.threats) traces.push(hemisphere(t));
    for (const z of sc.zones) traces.push(cylinder(z, top));
    D.vehicles.forEach(function (v, i) {
      const cd = v.t.map((t, k) => [t, v.v[k], v.h[k] === null ? null : v.h[k] * 1000,
        v.clearance.length ? v.clearance[k] : null, v.nearest[k]]);
      traces.push({
        type: "scatter3d", mode: "lines", name: v.name + " (T = " + fmt(v.T, 1) + " s)",
        x: v.x, y: v.y, z: v.h, customdata: cd, line: { color: v.color, width: 6 },
        hovertemplate: v.name + "<br>t = %{customdata[0]:.1f} s<br>v = %{customdata[1]:.1f} m/s<br>h = %{customdata[2]:.0f} m" +
          "<br>obstacle margin = %{customdata[3]:.2f} km<br>nearest aircraft = %{customdata[4]:.2f} km<extra></extra>",
      });
      traces.push({
        type: "scatter3d", mode: "lines", showlegend: false, hoverinfo: "skip",
        x: v.x, y: v.y, z: v.x.map(() => 0), line: { color: v.color, width: 2 }, opacity: 0.35,
      });
      const n = v.t.length - 1;
      traces.push({
        type: "scatter3d", mode: "markers", showlegend: false, name: v.name,
        x: [v.x[0], v.x[n]], y: [v.y[0], v.y[n]], z: [v.h[0], v.h[n]],
        marker: { size: [5, 7], color: v.color, symbol: ["circle", "diamond"], line: { color: "#000", width: 1 } },
        text: ["initial point", "release point"], hovertemplate: v.name + " %{text}<extra></extra>",
      });
      // time marks
      const step = niceStep(Math.max.apply(null, D.vehicles.map((w) => w.T)), 6);
      const mx = [], my = [], mz = [], mt = [];
      for (let t = step; t < v.T - 0.25 * step; t += step) {
        const k = Math.round((t / v.T) * n);
        mx.push(v.x[k]); my.push(v.y[k]); mz.push(v.h[k]); mt.push(t.toFixed(0) + " s");
      }
      traces.push({
        type: "scatter3d", mode: "markers+text", showlegend: i === 0, name: "time marks every " + step + " s",
        x: mx, y: my, z: mz, text: mt, textposition: "top center", textfont: { size: 10, color: LIMIT },
        marker: { size: 3, color: "#000" }, hovertemplate: v.name + " t = %{text}<extra></extra>",
      });
      traces.push(box(sc.aar[i], v.color));
    });
    traces.push({
      type: "scatter3d", mode: "markers+text", name: "radar", x: sc.radars.map((r) => r.p[0]),
      y: sc.radars.map((r) => r.p[1]), z: sc.radars.map((r) => r.p[2]), text: sc.radars.map((r) => r.name),
      textposition: "bottom center", marker: { size: 5, color: "#000", symbol: "diamond" },
      hovertemplate: "radar %{text}<extra></extra>",
    });
    traces.push({
      type: "scatter3d", mode: "markers+text", name: "target", x: sc.targets.map((r) => r.p[0]),
      y: sc.targets.map((r) => r.p[1]), z: sc.targets.map((r) => r.p[2]), text: sc.targets.map((r) => r.name),
      textposition: "bottom center", marker: { size: 5, color: TARGET, symbol: "x" },
      hovertemplate: "target %{text}<extra></extra>",
    });
    const span = Math.max(sc.area[0][1] - sc.area[0][0], sc.area[1][1] - sc.area[1][0], 1);
    draw(plotDiv(s, "scene"), traces, {
      margin: { l: 0, r: 0, t: 10, b: 0 }, legend: { x: 0, y: 1 },
      scene: {
        xaxis: { title: { text: "x east (km)" } }, yaxis: { title: { text: "y north (km)" } },
        zaxis: { title: { text: "h (km)" }, range: [0, top] },
        aspectmode: "manual", aspectratio: { x: 1, y: 1, z: Math.max(0.4, top / span) },
        camera: { eye: { x: -1.4, y: -1.5, z: 0.9 } },
      },
    });
  }
  function niceStep(span, n) {
    const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  // ------------------------------------------------------------ time plots
  function hline(y, colr, dash, label) {
    return {
      shape: { type: "line", xref: "paper", x0: 0, x1: 1, y0: y, y1: y, line: { color: colr, dash: dash, width: 1.5 } },
      annotation: label ? { xref: "paper", x: 1, y: y, text: label, showarrow: false, xanchor: "right", yanchor: "bottom", font: { color: colr, size: 11 } } : null,
    };
  }
  function timePlot(parent, ytitle, traces, lines, extra) {
    const shapes = [], annotations = [];
    for (const l of lines) {
      shapes.push(l.shape);
      if (l.annotation) annotations.push(l.annotation);
    }
    for (const sh of (extra && extra.shapes) || []) shapes.push(sh);
    draw(plotDiv(parent), traces, {
      margin: { l: 70, r: 10, t: 10, b: 40 }, height: 320,
      xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: ytitle } },
      shapes: shapes, annotations: annotations, legend: { orientation: "v", x: 1.02, y: 1 }, hovermode: "x unified",
    });
  }
  function quantity(parent, key, ytitle, scale) {
    const traces = D.vehicles.map((v) => ({
      type: "scatter", mode: "lines", name: v.name, x: v.t, y: v[key].map((y) => (y === null ? null : y * scale)),
      line: { color: v.color, width: 2 },
    }));
    const L = D.limits, lines = [];
    const t1 = L.table1[key];
    if (t1) for (const b of t1) lines.push(hline(b, LIMIT, "dash", null));
    for (const u of L.user.filter((u) => u.q === key)) {
      if (u.lo !== null) lines.push(hline(u.lo, USER, "dot", u.label + " ≥ " + u.lo));
      if (u.hi !== null) lines.push(hline(u.hi, USER, "dot", u.label + " ≤ " + u.hi));
    }
    for (const a of L.arrivals.filter((a) => a.q === key)) {
      const v = D.vehicles[a.vehicle];
      traces.push({
        type: "scatter", mode: "markers", name: (v ? v.name + " " : "") + a.label + " at arrival", x: [a.t], y: [a.value],
        marker: { color: v ? v.color : "#000", size: 9, line: { color: "#000", width: 1 } },
        error_y: { type: "data", symmetric: false, array: [a.hi - a.value], arrayminus: [a.value - a.lo], color: v ? v.color : "#000" },
        hovertemplate: "arrival %{y} (bounds " + a.lo + " .. " + a.hi + ")<extra></extra>",
      });
    }
    const extra = {};
    if (key === "mu") {
      extra.shapes = [];
      D.vehicles.forEach(function (v) {
        let t0 = null;
        v.n_h.forEach(function (nh, k) {
          const low = nh !== null && nh < D.nh_undefined;
          if (low && t0 === null) t0 = v.t[Math.max(0, k - 1)];
          if (!low && t0 !== null) { extra.shapes.push(shade(t0, v.t[k])); t0 = null; }
        });
        if (t0 !== null) extra.shapes.push(shade(t0, v.t[v.t.length - 1]));
      });
    }
    timePlot(parent, ytitle, traces, lines, extra);
  }
  function shade(t0, t1) {
    return { type: "rect", xref: "x", yref: "paper", x0: t0, x1: t1, y0: 0, y1: 1, fillcolor: "#e6e6e6", line: { width: 0 }, layer: "below" };
  }
  function histories() {
    const s = section("Time histories", "Dashed: Table 1 limits; dotted green: the scenario's own term bounds; markers with bars: terminal conditions at arrival. The bank angle is undefined where n_h < " + D.nh_undefined + " g (shaded) and is not drawn there.");
    quantity(s, "h", "altitude h (m)", 1000);
    quantity(s, "v", "speed v (m/s)", 1);
    quantity(s, "gamma", "flight-path angle γ (deg)", 1);
    quantity(s, "psi", "heading ψ (deg)", 1);
    quantity(s, "mu", "bank angle μ (deg)", 1);
    quantity(s, "n_x", "n_x (g)", 1);
    quantity(s, "n_h", "n_h (g)", 1);
  }
  function margins() {
    const s = section("Margins", "Pairwise separation over the common time of each pair, the smallest obstacle clearance of each aircraft, and the scenario's own path and pairwise terms with their bounds.");
    if (D.separation.length) {
      const tr = D.separation.map((p, i) => ({
        type: "scatter", mode: "lines", name: p.name, x: p.t, y: p.d, line: { color: PALETTE[(D.vehicles.length + i) % 9], width: 2 },
      }));
      timePlot(s, "separation (km)", tr, [hline(D.d_safe_km, THREAT, "dash", "d_safe = " + D.d_safe_km + " km")]);
    }
    const cl = D.vehicles.filter((v) => v.clearance.length).map((v) => ({
      type: "scatter", mode: "lines", name: v.name, x: v.t, y: v.clearance, line: { color: v.color, width: 2 },
    }));
    if (cl.length) timePlot(s, "obstacle clearance (km)", cl, [hline(0, LIMIT, "dash", null)]);
    const rowPlot = function (p, pair) {
      const tr = p.curves.map((c) => ({
        type: "scatter", mode: "lines", name: c.name, x: c.t, y: c.v,
        line: { color: PALETTE[((pair ? D.vehicles.length : 0) + c.index) % 9], width: 2 },
      }));
      const lines = [];
      if (p.lo !== null) lines.push(hline(p.lo, LIMIT, "dash", "≥ " + p.lo));
      if (p.hi !== null) lines.push(hline(p.hi, LIMIT, "dash", "≤ " + p.hi));
      timePlot(s, p.label + (p.unit ? " (" + p.unit + ")" : ""), tr, lines);
    };
    for (const p of D.path_terms) rowPlot(p, false);
    for (const p of D.pair_terms) rowPlot(p, true);
  }
  function exposure() {
    if (!D.radars.length) return;
    const s = section("Radar exposure", "Detection probability P_d of each radar (thin) and of all radars, PRD = 1 - Π(1 - P_d) (thick), weighted w_r = " + D.w_r + " in the objective.");
    D.vehicles.forEach(function (v) {
      if (!v.pd) return;
      const tr = v.pd.map((p, k) => ({
        type: "scatter", mode: "lines", name: "P_d " + D.radars[k], x: v.t, y: p, line: { color: PALETTE[(k + 3) % 9], width: 1.5 },
      }));
      tr.push({ type: "scatter", mode: "lines", name: v.name + " PRD (mean " + fmt(v.mean_prd, 4) + ")", x: v.t, y: v.prd, line: { color: "#000", width: 2.5 } });
      timePlot(s, v.name + " detection P", tr, []);
    });
  }
  function terminalTable() {
    if (!D.terminal.length) return;
    const s = section("Terminal conditions", "At arrival (tau = 1); the altitude, speed and flight-path angle rows are on their plots above.");
    const t = el("table");
    const head = el("tr");
    for (const h of ["vehicle", "condition", "value", "lower", "upper", "unit", ""]) head.appendChild(el("th", {}, h));
    t.appendChild(head);
    for (const r of D.terminal) {
      const row = el("tr");
      for (const c of [r.vehicle, r.row, r.value, r.lo, r.hi, r.unit, r.holds ? "holds" : "VIOLATED"]) row.appendChild(el("td", {}, String(c)));
      t.appendChild(row);
    }
    s.appendChild(t);
  }
  function vehiclesTable() {
    const s = section("Vehicles");
    const t = el("table");
    const head = el("tr");
    for (const h of ["vehicle", "arrival T (s)", "mean PRD"]) head.appendChild(el("th", {}, h));
    t.appendChild(head);
    for (const v of D.vehicles) {
      const row = el("tr");
      for (const c of [v.name, fmt(v.T, 2), fmt(v.mean_prd, 4)]) row.appendChild(el("td", {}, c));
      t.appendChild(row);
    }
    s.appendChild(t);
  }

  vehiclesTable();
  scene3d();
  histories();
  margins();
  exposure();
  terminalTable();
  const st = el("p", { id: "ctp-status", class: "note" }, "drawn " + drawn + " figures");
  root.appendChild(st);
  console.log("ctp-report: drawn " + drawn + " figures");
})();
