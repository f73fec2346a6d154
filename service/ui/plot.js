// Small SVG drawings: a line chart with labelled axes (the P-H curve; several curves overlay,
// as a sweep's page will need) and the specimen (discs, walls, broken contacts).

const SVG = "http://www.w3.org/2000/svg";
export const H_LABEL = "H, specimen height [cm]";
export const P_LABEL = "P, load per unit depth [dyn/cm]";
const COLOURS = ["#1f5fa8", "#c2410c", "#15803d", "#7e22ce", "#a16207", "#0e7490"];

function el(name, attrs = {}, text = null) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (text !== null) node.textContent = text;
  return node;
}

// Round tick values (1, 2 or 5 times a power of ten), about `count` of them over [lo, hi].
export function ticks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  }
  return out;
}

const label = (v) => Number(v.toPrecision(4)).toString();

function extent(values, pad) {
  const finite = values.filter(Number.isFinite);
  if (!finite.length) return [0, 1];
  let lo = Math.min(...finite);
  let hi = Math.max(...finite);
  if (hi === lo) {
    const d = Math.abs(hi) || 1;
    lo -= d * 0.05;
    hi += d * 0.05;
  }
  const d = (hi - lo) * pad;
  return [lo - d, hi + d];
}

// Draw `series` ([{name, x: [...], y: [...]}]) into `svg`, sized to its box on the page.
// options: xLabel, yLabel (with units), invertX (H falls as loading proceeds), empty (text
// shown when there is nothing to draw yet).
export function lineChart(svg, series, options) {
  const width = Math.max(280, Math.round(svg.parentElement.clientWidth || 640));
  const height = Math.round(Math.min(420, Math.max(220, width * 0.62)));
  // the y label stands above the plot, level: readable, and it fits a phone's narrow chart
  const m = { left: 64, right: 14, top: 30, bottom: 46 };
  svg.replaceChildren();
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("width", width);
  svg.setAttribute("height", height);
  const xs = series.flatMap((s) => s.x);
  const ys = series.flatMap((s) => s.y);
  const [x0, x1] = extent(xs, 0.02);
  const [y0, y1] = extent(ys.concat([0]), 0.05);
  const W = width - m.left - m.right;
  const H = height - m.top - m.bottom;
  const px = (x) => m.left + (options.invertX ? (x1 - x) / (x1 - x0) : (x - x0) / (x1 - x0)) * W;
  const py = (y) => m.top + (1 - (y - y0) / (y1 - y0)) * H;
  const axes = el("g", { class: "axes" });
  axes.append(el("rect", { x: m.left, y: m.top, width: W, height: H, class: "frame" }));
  for (const t of ticks(x0, x1, Math.max(2, Math.floor(W / 90)))) {
    axes.append(el("line", { x1: px(t), x2: px(t), y1: m.top, y2: m.top + H, class: "grid" }));
    axes.append(el("text", { x: px(t), y: m.top + H + 16, class: "tick x" }, label(t)));
  }
  for (const t of ticks(y0, y1, Math.max(2, Math.floor(H / 60)))) {
    axes.append(el("line", { x1: m.left, x2: m.left + W, y1: py(t), y2: py(t), class: "grid" }));
    axes.append(el("text", { x: m.left - 6, y: py(t) + 4, class: "tick y" }, label(t)));
  }
  axes.append(el("text", { x: m.left + W / 2, y: height - 8, class: "axis-label" }, options.xLabel));
  axes.append(el("text", { x: 4, y: 16, class: "axis-label y" }, options.yLabel));
  svg.append(axes);
  let drawn = 0;
  series.forEach((s, k) => {
    const points = [];
    s.x.forEach((x, i) => {
      if (Number.isFinite(x) && Number.isFinite(s.y[i])) points.push(`${px(x).toFixed(1)},${py(s.y[i]).toFixed(1)}`);
    });
    drawn += points.length;
    if (points.length) {
      const line = el("polyline", { points: points.join(" "), class: "curve", stroke: COLOURS[k % COLOURS.length] });
      line.append(el("title", {}, s.name));
      svg.append(line);
    }
  });
  if (!drawn && options.empty) {
    svg.append(el("text", { x: m.left + W / 2, y: m.top + H / 2, class: "empty" }, options.empty));
  }
  if (series.length > 1) {
    series.forEach((s, k) => {
      const y = m.top + 14 + 16 * k;
      svg.append(el("line", { x1: m.left + 10, x2: m.left + 30, y1: y - 4, y2: y - 4, stroke: COLOURS[k % COLOURS.length], class: "legend-line" }));
      svg.append(el("text", { x: m.left + 36, y, class: "legend" }, s.name));
    });
  }
  svg.dataset.points = String(drawn);
  return drawn;
}

// Draw a specimen document (cem_core.specimen.specimen: discs, walls, cracks, box; cm) into
// `svg`, y upwards. Returns the number of discs drawn.
export function drawSpecimen(svg, doc) {
  svg.replaceChildren();
  const [[xmin, ymin], [xmax, ymax]] = doc.box;
  const w = xmax - xmin;
  const h = ymax - ymin;
  svg.setAttribute("viewBox", `${xmin} ${-ymax} ${w} ${h}`);
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  const flip = el("g", { transform: "scale(1 -1)" });
  const discs = el("g", { class: "discs" });
  const { x, y, r } = doc.discs;
  for (let i = 0; i < r.length; i++) {
    if ([x[i], y[i], r[i]].every(Number.isFinite)) discs.append(el("circle", { cx: x[i], cy: y[i], r: r[i] }));
  }
  flip.append(discs);
  for (const wall of doc.walls) {
    flip.append(
      el("line", {
        x1: wall.from[0], y1: wall.from[1], x2: wall.to[0], y2: wall.to[1],
        class: wall.active ? "wall" : "wall inactive",
      }),
    );
  }
  const cracks = el("g", { class: "cracks" });
  for (const [a, b] of doc.cracks) cracks.append(el("line", { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }));
  flip.append(cracks);
  svg.append(flip);
  svg.dataset.discs = String(r.length);
  return r.length;
}
