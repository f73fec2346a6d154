// The page's views: sign-in, the job list with the submit form, a job's page, and any other
// OGC document (landing page, conformance, processes) as headings, links and JSON.
// Text from the server is always set with textContent, never parsed as HTML.

import { ApiError, download, followStatus, getJSON, postJSON, setToken } from "/ui/api.js";
import { drawSpecimen, lineChart } from "/ui/plot.js";

const TERMINAL = new Set(["successful", "failed", "dismissed"]);
const H_LABEL = "H, specimen height [cm]";
const P_LABEL = "P, load per unit depth [dyn/cm]";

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

const fmtTime = (iso) => (iso ? new Date(iso).toLocaleString() : "–");
const fmtNum = (v, unit = "") => (Number.isFinite(v) ? `${Number(v.toPrecision(4))}${unit ? " " + unit : ""}` : "–");

function seconds(a, b) {
  if (!a) return "–";
  const s = ((b ? new Date(b) : new Date()) - new Date(a)) / 1000;
  return s < 120 ? `${s.toFixed(1)} s` : `${(s / 60).toFixed(1)} min`;
}

// ---- sign-in -------------------------------------------------------------------------
export function signInView(main, message, onDone) {
  const input = h("input", { id: "token", name: "token", type: "password", autocomplete: "off", required: true, "aria-describedby": "token-error" });
  const error = h("p", { id: "token-error", class: "field-error", role: "alert" }, message || "");
  const form = h(
    "form",
    { id: "signin", class: "card" },
    h("h2", {}, "Sign in"),
    h("p", {}, "Paste a bearer token made with ", h("code", {}, "cem token create --owner NAME"), ". It is kept in this tab only."),
    h("label", { for: "token" }, "Token"),
    input,
    error,
    h("button", { type: "submit" }, "Sign in"),
  );
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    setToken(input.value.trim());
    try {
      await getJSON("/jobs?limit=1");
      onDone();
    } catch (err) {
      setToken(null);
      error.textContent = err instanceof ApiError && err.status === 401 ? "The server refused this token." : String(err.message);
      input.setAttribute("aria-invalid", "true");
      input.focus();
    }
  });
  main.replaceChildren(form);
  input.focus();
}

// ---- job list and submit form ------------------------------------------------------
function progressBar(value, label) {
  return h("progress", { max: 100, value, "aria-label": label }, `${value} %`);
}

function jobRow(job) {
  return h(
    "tr",
    { "data-job": job.jobID },
    h("td", {}, h("a", { href: `/jobs/${encodeURIComponent(job.jobID)}` }, job.jobID)),
    h("td", {}, h("span", { class: `status ${job.status}` }, job.status)),
    h("td", {}, progressBar(job.progress ?? 0, `progress of ${job.jobID}`), ` ${job.progress ?? 0} %`),
    h("td", {}, fmtTime(job.created)),
    h("td", {}, fmtTime(job.started)),
    h("td", {}, fmtTime(job.finished)),
    h("td", {}, job.started ? seconds(job.started, job.finished) : "–"),
  );
}

// A table of jobs (the job list, and a sweep's member table).
export function jobTable(jobs, caption) {
  return h(
    "table",
    { class: "jobs" },
    h("caption", {}, caption),
    h("thead", {}, h("tr", {}, ["job", "status", "progress", "created", "started", "finished", "run time"].map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", {}, jobs.map(jobRow)),
  );
}

// Field of a 422 error -> the form control it is shown next to (else the case text).
const FIELD_CONTROLS = { "inputs.case.duration": "duration", "inputs.case.name": "name" };

function clearErrors(form) {
  for (const p of form.querySelectorAll(".field-error")) p.replaceChildren();
  for (const c of form.querySelectorAll("[aria-invalid]")) c.removeAttribute("aria-invalid");
}

function showError(form, control, lines) {
  const p = form.querySelector(`#${control}-error`);
  for (const line of lines) p.append(h("span", {}, line));
  form.querySelector(`#${control}`).setAttribute("aria-invalid", "true");
}

function showProblem(form, problem) {
  const errors = problem.errors || [];
  const byControl = new Map();
  for (const e of errors) {
    const control = FIELD_CONTROLS[e.field] || "case";
    const where = e.field?.replace(/^inputs\.case\.?/, "") || "case";
    const text = control === "case" ? `${where}: ${e.message}` : e.message;
    byControl.set(control, [...(byControl.get(control) || []), text]);
  }
  if (!errors.length) byControl.set("case", [problem.detail || problem.title || "the server refused the case"]);
  for (const [control, lines] of byControl) showError(form, control, lines);
  form.querySelector("[aria-invalid]")?.focus();
}

function submitForm(examples) {
  const field = (id, text, control, help) => [
    h("label", { for: id }, text),
    help ? h("p", { id: `${id}-help`, class: "help" }, help) : null,
    control,
    h("p", { id: `${id}-error`, class: "field-error", "aria-live": "polite" }),
  ];
  const described = (id, help) => `${id}-error${help ? ` ${id}-help` : ""}`;
  const select = h(
    "select",
    { id: "example", name: "example", "aria-describedby": "example-error" },
    h("option", { value: "" }, "(choose an example)"),
    examples.map((e) => h("option", { value: e.name }, e.title === e.name ? e.name : `${e.name}: ${e.title}`)),
  );
  const file = h("input", { id: "casefile", name: "casefile", type: "file", accept: ".json,application/json", "aria-describedby": described("casefile", true) });
  const text = h("textarea", { id: "case", name: "case", rows: 12, spellcheck: "false", "aria-describedby": described("case", true) });
  const duration = h("input", { id: "duration", name: "duration", type: "text", inputmode: "decimal", "aria-describedby": described("duration", true) });
  const name = h("input", { id: "name", name: "name", type: "text", "aria-describedby": described("name", true) });
  const status = h("p", { id: "form-status", role: "status" });
  const form = h(
    "form",
    { id: "submit-form", class: "card", novalidate: true },
    h("h2", {}, "Submit a case"),
    field("example", "Example case", select),
    field("casefile", "Or a case file", file, "A JSON case file (for YAML or TOML use cem submit)."),
    field("case", "Case (JSON)", text, "Loaded from the example or the file; you may edit it."),
    h(
      "div",
      { class: "row" },
      h("div", {}, field("duration", "Duration [s]", duration, "Leave empty to keep the case's.")),
      h("div", {}, field("name", "Name", name, "Leave empty to keep the case's.")),
    ),
    h("button", { type: "submit" }, "Submit"),
    status,
  );
  select.addEventListener("change", () => {
    const e = examples.find((x) => x.name === select.value);
    if (e) text.value = JSON.stringify(e.case, null, 1);
  });
  file.addEventListener("change", async () => {
    clearErrors(form);
    const f = file.files[0];
    if (!f) return;
    try {
      text.value = JSON.stringify(JSON.parse(await f.text()), null, 1);
    } catch (err) {
      showError(form, "casefile", [`${f.name} is not JSON: ${err.message}`]);
    }
  });
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors(form);
    status.textContent = "";
    let doc;
    try {
      doc = JSON.parse(text.value);
    } catch (err) {
      showError(form, "case", [text.value.trim() ? `not JSON: ${err.message}` : "choose an example or a file, or write a case"]);
      text.focus();
      return;
    }
    if (duration.value.trim()) {
      const d = Number(duration.value);
      if (!Number.isFinite(d)) {
        showError(form, "duration", [`${JSON.stringify(duration.value)} is not a number`]);
        duration.focus();
        return;
      }
      doc.duration = d;
    }
    if (name.value.trim()) doc.name = name.value.trim();
    status.textContent = "Submitting…";
    try {
      const job = await postJSON("/processes/cem-simulation/execution", { inputs: { case: doc } });
      status.textContent = `Submitted job ${job.jobID}.`;
      location.assign(`/jobs/${encodeURIComponent(job.jobID)}`);
    } catch (err) {
      status.textContent = err instanceof ApiError ? `The server refused the case (HTTP ${err.status}).` : String(err.message);
      if (err instanceof ApiError) showProblem(form, err.problem);
    }
  });
  return form;
}

export async function jobListView(main) {
  const [examples, list] = await Promise.all([getJSON("/examples"), getJSON("/jobs?limit=50")]);
  const holder = h("section", { id: "job-list", "aria-live": "polite" });
  const render = (jobs) => holder.replaceChildren(jobs.length ? jobTable(jobs, "Your jobs, newest first") : h("p", {}, "No jobs yet."));
  render(list.jobs);
  main.replaceChildren(h("h1", {}, "Jobs"), holder, submitForm(examples.examples));
  // refresh while any job is still queued or running (there is no list stream)
  const timer = setInterval(async () => {
    if (!main.contains(holder)) return clearInterval(timer);
    try {
      const fresh = await getJSON("/jobs?limit=50");
      if (fresh.jobs.some((j) => !TERMINAL.has(j.status)) || list.jobs.some((j) => !TERMINAL.has(j.status))) render(fresh.jobs);
      list.jobs = fresh.jobs;
    } catch {
      // the server is restarting: the next tick tries again
    }
  }, 2000);
}

// ---- a job's page --------------------------------------------------------------------
function dl(pairs) {
  return h("dl", { class: "facts" }, pairs.flatMap(([k, v, id]) => [h("dt", {}, k), h("dd", id ? { id } : {}, v)]));
}

function figure(id, caption, description) {
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.id = id;
  svg.setAttribute("role", "img");
  svg.setAttribute("aria-labelledby", `${id}-caption`);
  svg.setAttribute("aria-describedby", `${id}-desc`);
  return h("figure", { class: "plot" }, svg, h("figcaption", { id: `${id}-caption` }, caption), h("p", { id: `${id}-desc`, class: "help" }, description));
}

function phSeries(ph, name) {
  return [{ name, x: ph.height, y: ph.load }];
}

function peakText(ph) {
  let k = -1;
  ph.load.forEach((v, i) => {
    if (Number.isFinite(v) && (k < 0 || v > ph.load[k])) k = i;
  });
  return k < 0 ? "no load yet" : `${ph.load.length} samples; highest P = ${fmtNum(ph.load[k], "dyn/cm")} at H = ${fmtNum(ph.height[k], "cm")}`;
}

export async function jobView(main, jobID) {
  let job;
  try {
    job = await getJSON(`/jobs/${encodeURIComponent(jobID)}`);
  } catch (err) {
    if (err instanceof ApiError && err.status === 404) {
      main.replaceChildren(h("h1", {}, "No such job"), h("p", { id: "not-found", role: "alert" }, `There is no job ${jobID} among your jobs.`), h("p", {}, h("a", { href: "/ui/" }, "Your jobs")));
      return;
    }
    throw err;
  }
  const progress = progressBar(job.progress ?? 0, "progress");
  const pct = h("span", { id: "progress-text" }, `${job.progress ?? 0} %`);
  const connection = h("p", { id: "connection", role: "status" });
  const facts = h("div", {});
  const ph = figure("ph-plot", "P–H curve: load per unit depth against specimen height (height falls to the right as the platen moves down).", "No samples yet.");
  const snap = figure("specimen", "The specimen at the latest frame: discs, walls (dashed: switched off), contacts broken in tension (red).", "No frame yet.");
  const summary = h("section", { id: "summary" });
  const downloads = h("section", { id: "downloads" });
  main.replaceChildren(
    h("p", {}, h("a", { href: "/ui/" }, "← Your jobs")),
    h("h1", {}, `Job ${job.jobID}`),
    h("div", { class: "progress-line" }, progress, pct),
    connection,
    facts,
    h("div", { class: "plots" }, ph, snap),
    summary,
    downloads,
  );
  const phSvg = ph.querySelector("svg");
  const snapSvg = snap.querySelector("svg");
  let curve = null;
  const drawCurve = () => {
    if (!curve) return lineChart(phSvg, [], { xLabel: H_LABEL, yLabel: P_LABEL, invertX: true, empty: "waiting for the first samples" });
    lineChart(phSvg, phSeries(curve, `job ${job.jobID}`), { xLabel: H_LABEL, yLabel: P_LABEL, invertX: true, empty: "this case has no P–H probe" });
    ph.querySelector(".help").textContent = curve.height.length ? peakText(curve) : "This case has no P–H probe.";
  };
  const showSpecimen = (doc) => {
    if (!doc.discs) {
      snap.querySelector(".help").textContent = doc.reason || "No frame.";
      return;
    }
    drawSpecimen(snapSvg, doc);
    snap.querySelector(".help").textContent = `t = ${fmtNum(doc.time, "s")} (step ${doc.step}); ${doc.discs.r.length} discs; ${doc.broken} contacts broken in tension. Lengths in cm.`;
  };
  drawCurve();
  window.addEventListener("resize", drawCurve);

  const renderFacts = (j) => {
    progress.value = j.progress ?? 0;
    pct.textContent = `${j.progress ?? 0} %`;
    const rows = [
      ["status", h("span", { class: `status ${j.status}` }, j.status), "status"],
      ["created", fmtTime(j.created)],
      ["started", fmtTime(j.started)],
      ["finished", fmtTime(j.finished)],
      ["run time", j.started ? seconds(j.started, j.finished) : "–"],
      ["attempt", String(j.attempt ?? "–")],
    ];
    if (j.message) rows.push(["message", j.message, "message"]);
    if (j.failure) rows.push(["failure", j.failure, "failure"]);
    facts.replaceChildren(dl(rows));
  };
  renderFacts(job);

  let liveBusy = false;
  let liveAt = 0;
  const refreshLive = async () => {
    if (liveBusy || Date.now() - liveAt < 1000) return;
    liveBusy = true;
    liveAt = Date.now();
    try {
      const live = await getJSON(`/jobs/${encodeURIComponent(jobID)}/live`);
      curve = live.ph;
      drawCurve();
      showSpecimen(live.specimen);
    } catch {
      // not sampled yet, or just finished: the next status says which
    } finally {
      liveBusy = false;
    }
  };
  const showResults = async () => {
    const manifest = await getJSON(`/jobs/${encodeURIComponent(jobID)}/results`);
    const [phDoc, snapDoc, sum] = await Promise.all([
      getJSON(manifest["ph-curve"].href),
      getJSON(manifest.snapshot.href),
      getJSON(manifest.summary.href),
    ]);
    curve = phDoc;
    drawCurve();
    showSpecimen(snapDoc);
    const run = sum.run || {};
    const breaks = Object.entries(sum.breaks || {}).map(([k, v]) => `${v} ${k}`).join(", ") || "none";
    summary.replaceChildren(
      h("h2", {}, "Summary"),
      dl([
        ["peak load P", fmtNum(sum.peak?.load, "dyn/cm"), "peak-load"],
        ["height at the peak", fmtNum(sum.peak?.height, "cm")],
        ["platen travel at the peak", fmtNum(run.peak_travel, "cm")],
        ["peak passed", run.peak_reached === true ? "yes" : run.peak_reached === false ? "no" : "–"],
        ["time of the peak", fmtNum(sum.peak?.time, "s")],
        ["elements", String(run.n_elements ?? "–")],
        ["steps", String(run.steps ?? "–")],
        ["Δt", fmtNum(run.dt, "s")],
        ["Δt margin (critical / Δt)", fmtNum(sum.dt_margin)],
        ["energy balance", run.energy_balance ? `${run.energy_balance} (relative error ${fmtNum(run.energy_balance_relative)})` : "–"],
        ["wall time", fmtNum(sum.wall_time_s, "s")],
        ["broken points", breaks],
      ]),
    );
    const files = { trajectory: "trajectory.h5", "trajectory-xdmf": "trajectory.xmf", "ph-curve": "ph-curve.json", events: "events.json", summary: "summary.json", snapshot: "snapshot.json" };
    const item = (name, href, file, type, size) =>
      h("li", {}, h("a", { href, download: file, onclick: (ev) => { ev.preventDefault(); download(href, file).catch((e) => alert(e.message)); } }, file), ` (${type}, ${size} bytes)`);
    downloads.replaceChildren(
      h("h2", {}, "Downloads"),
      h("ul", {}, Object.entries(manifest).flatMap(([name, ref]) => [
        item(name, ref.href, files[name] || name, ref.type, ref.size),
        ...(ref.alternates || []).map((alt) => item(name, `${ref.href}?f=csv`, (files[name] || name).replace(/\.json$/, ".csv"), alt.type, alt.size)),
      ])),
    );
  };

  const controller = new AbortController();
  const onStatus = (j) => {
    job = j;
    renderFacts(j);
    if (j.status === "running") refreshLive();
    if (j.status === "successful") showResults().catch((e) => (summary.textContent = `Results: ${e.message}`));
    return TERMINAL.has(j.status);
  };
  const onState = (state) => {
    connection.textContent = state === "reconnecting" ? "Connection lost: reconnecting to the server…" : "";
    connection.dataset.state = state;
  };
  if (TERMINAL.has(job.status)) onStatus(job);
  else followStatus(`/jobs/${encodeURIComponent(jobID)}/events`, onStatus, { signal: controller.signal, onState }).catch((e) => (connection.textContent = e.message));
}

// ---- any other OGC document (landing page, conformance, processes, results) -----------
export async function documentView(main, path) {
  const doc = await getJSON(path);
  const links = (doc.links || []).map((l) =>
    h("li", {}, h("a", { href: l.href }, l.title || l.href), ` (${l.rel}${l.type ? ", " + l.type : ""})`),
  );
  main.replaceChildren(
    h("h1", {}, doc.title || path),
    doc.description ? h("p", {}, doc.description) : null,
    links.length ? h("section", {}, h("h2", {}, "Links"), h("ul", {}, links)) : null,
    h("details", {}, h("summary", {}, "The JSON document"), h("pre", {}, JSON.stringify(doc, null, 1))),
  );
}
