// Shared pieces of the views: building elements (text is always set as text, never parsed
// as HTML), formatting numbers and times, the progress bar.

export const TERMINAL = new Set(["successful", "failed", "dismissed"]);

export function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === false || v === null || v === undefined) continue;
    if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) if (c !== null && c !== undefined) node.append(c);
  return node;
}

export const fmtTime = (iso) => (iso ? new Date(iso).toLocaleString() : "–");
export const fmtNum = (v, unit = "") => (Number.isFinite(v) ? `${Number(v.toPrecision(4))}${unit ? " " + unit : ""}` : "–");

export function seconds(a, b) {
  if (!a) return "–";
  const s = ((b ? new Date(b) : new Date()) - new Date(a)) / 1000;
  return s < 120 ? `${s.toFixed(1)} s` : `${(s / 60).toFixed(1)} min`;
}

export function progressBar(value, label) {
  return h("progress", { max: 100, value, "aria-label": label }, `${value} %`);
}

export function dl(pairs) {
  return h("dl", { class: "facts" }, pairs.flatMap(([k, v, id]) => [h("dt", {}, k), h("dd", id ? { id } : {}, v)]));
}

// An SVG figure with its caption and a description that the page keeps up to date.
export function figure(id, caption, description) {
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.id = id;
  svg.setAttribute("role", "img");
  svg.setAttribute("aria-labelledby", `${id}-caption`);
  svg.setAttribute("aria-describedby", `${id}-desc`);
  return h("figure", { class: "plot" }, svg, h("figcaption", { id: `${id}-caption` }, caption), h("p", { id: `${id}-desc`, class: "help" }, description));
}
