// A small SVG line chart with two series on their own y axes (left and right) over a shared x axis.

const NS = "http://www.w3.org/2000/svg";

function el(tag, attrs = {}, text) {
  const node = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (text !== undefined) node.textContent = text;
  return node;
}

// "Nice" tick values covering [lo, hi] (1, 2, 5 times a power of ten).
export function ticks(lo, hi, count = 5) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return [];
  if (hi === lo) {
    hi = lo + 1;
  }
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  // the finest 1-2-5 step that gives at most count + 1 intervals
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => (hi - lo) / s <= count + 1) ?? 10 * mag;
  const out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(Number(t.toPrecision(12)));
  return out;
}

function label(v) {
  const a = Math.abs(v);
  if (a >= 1e4) return `${(v / 1000).toFixed(a >= 1e5 ? 0 : 1)}k`;
  if (a > 0 && a < 0.01) return v.toExponential(0);
  return String(Number(v.toPrecision(4)));
}

export class DualChart {
  // series: [{key, name, color}, {key, name, color}]: the first on the left axis, the second on the right
  constructor(svg, series, { xLabel = "s" } = {}) {
    this.svg = svg;
    this.series = series;
    this.xLabel = xLabel;
    this.points = []; // {x, [key]: value}
  }

  // Points stay sorted by x: a late one (a stored sample sent again after a reconnect) goes where it
  // belongs; one at an existing x updates that point.
  add(point, { draw = true } = {}) {
    const pts = this.points;
    let i = pts.length;
    while (i > 0 && pts[i - 1].x > point.x) i--;
    if (i > 0 && pts[i - 1].x === point.x) pts[i - 1] = { ...pts[i - 1], ...point };
    else pts.splice(i, 0, point);
    if (draw) this.draw();
  }

  draw() {
    const svg = this.svg;
    const width = svg.clientWidth || 600;
    const height = svg.clientHeight || 240;
    svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    svg.replaceChildren();
    const m = { top: 14, right: 54, bottom: 28, left: 54 };
    const w = width - m.left - m.right;
    const hgt = height - m.top - m.bottom;
    const pts = this.points;
    if (pts.length === 0) {
      svg.append(el("text", { x: width / 2, y: height / 2, "text-anchor": "middle" }, "waiting for progress…"));
      return;
    }
    // time from the job's start: the axis begins at 0 (or earlier data, if any)
    const xs = pts.map((p) => p.x);
    const x0 = Math.min(0, ...xs);
    const x1 = Math.max(...xs, x0 + 1);
    const sx = (x) => m.left + ((x - x0) / (x1 - x0 || 1)) * w;
    const g = el("g");
    svg.append(g);

    const xt = ticks(x0, x1, Math.max(2, Math.floor(w / 90)));
    const grid = el("g", { class: "grid" });
    g.append(grid);
    for (const t of xt) {
      g.append(el("text", { x: sx(t), y: m.top + hgt + 18, "text-anchor": "middle" }, `${label(t)} ${this.xLabel}`));
    }
    this.series.forEach((s, i) => {
      const vals = pts.map((p) => p[s.key]).filter((v) => typeof v === "number" && Number.isFinite(v));
      if (vals.length === 0) return;
      let lo = Math.min(...vals);
      let hi = Math.max(...vals);
      if (lo === hi) {
        lo -= Math.abs(lo) * 0.1 || 0.5;
        hi += Math.abs(hi) * 0.1 || 0.5;
      }
      if (s.zero !== false && lo > 0) lo = 0;
      const yt = ticks(lo, hi, 4);
      lo = Math.min(lo, yt[0] ?? lo);
      hi = Math.max(hi, yt[yt.length - 1] ?? hi);
      const sy = (v) => m.top + hgt - ((v - lo) / (hi - lo || 1)) * hgt;
      const axisX = i === 0 ? m.left - 8 : m.left + w + 8;
      for (const t of yt) {
        if (i === 0) grid.append(el("line", { x1: m.left, x2: m.left + w, y1: sy(t), y2: sy(t) }));
        g.append(el("text", { x: axisX, y: sy(t) + 4, "text-anchor": i === 0 ? "end" : "start", fill: s.color }, label(t)));
      }
      let d = "";
      let started = false;
      for (const p of pts) {
        const v = p[s.key];
        if (typeof v !== "number" || !Number.isFinite(v)) continue;
        d += `${started ? "L" : "M"}${sx(p.x).toFixed(1)},${sy(v).toFixed(1)}`;
        started = true;
      }
      const path = el("path", { d, fill: "none", stroke: s.color, "stroke-width": 2, "stroke-linejoin": "round", "data-series": s.key });
      g.append(path);
      if (vals.length === 1) {
        const p = pts.find((q) => typeof q[s.key] === "number");
        g.append(el("circle", { cx: sx(p.x), cy: sy(p[s.key]), r: 3, fill: s.color }));
      }
    });
    const axis = el("g", { class: "axis" });
    axis.append(el("line", { x1: m.left, x2: m.left + w, y1: m.top + hgt, y2: m.top + hgt }));
    g.append(axis);
  }
}
