// A study's page (cem-sweep, cem-converge; /jobs/{id} of a study, /jobs/{id}/members): its
// progress from its event stream, the member table (each member a job with its own page),
// and once every member has ended the sweep's table with the overlay of the members' P-H
// curves (one series per member), or the ladder's verdicts; the downloads.

import { followStatus, getJSON } from "/ui/api.js";
import { TERMINAL, dl, figure, fmtNum, h, progressBar } from "/ui/dom.js";
import { H_LABEL, P_LABEL, lineChart } from "/ui/plot.js";
import { downloadList, jobTable } from "/ui/views.js";

const STUDY_FILES = { table: "sweep.json", overlay: "overlay.png", report: "converge.json", plot: "converge.png", members: "members.json" };

// "cohesion=0, dt=2.5e-05": each grid value by its field's last name (as cem sweep labels).
const memberLabel = (row, fields) => fields.map((f) => `${f.split(".").pop()}=${JSON.stringify(row[f])}`).join(", ");

function sweepTable(table) {
  const fields = Object.keys(table.grids);
  const head = ["member", ...fields.map((f) => f.split(".").pop()), "status", "peak P [dyn/cm]", "travel at peak [cm]", "CPU [s]", "cause"];
  return h(
    "table",
    { class: "jobs", id: "sweep-table" },
    h("caption", {}, `The sweep's table: ${table.members.length} members of ${table.case}`),
    h("thead", {}, h("tr", {}, head.map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", {}, table.members.map((r) => h(
      "tr",
      { "data-member": r.member },
      h("td", {}, String(r.member)),
      fields.map((f) => h("td", {}, JSON.stringify(r[f]))),
      h("td", {}, h("span", { class: `status ${r.status === "complete" ? "successful" : "failed"}` }, r.status)),
      h("td", {}, fmtNum(r.peak_load)),
      h("td", {}, fmtNum(r.peak_travel)),
      h("td", {}, fmtNum(r.cpu_s)),
      h("td", { class: "cause" }, r.cause || ""),
    ))),
  );
}

function verdicts(report) {
  return dl(Object.entries(report.quantities).map(([name, v]) => [
    name,
    v.converged
      ? `${fmtNum(v.estimate)} ± ${fmtNum(v.band)} (order ${fmtNum(v.order)})${v.cheapest ? `; cheapest under the tolerance: dt = ${fmtNum(v.cheapest.dt, "s")}` : ""}`
      : `does not converge: ${v.reason}`,
    `verdict-${name}`,
  ]));
}

export async function studyView(main, job) {
  const jobID = job.jobID;
  const sweep = job.processID === "cem-sweep";
  const progress = progressBar(job.progress ?? 0, "progress");
  const pct = h("span", { id: "progress-text" }, `${job.progress ?? 0} %`);
  const connection = h("p", { id: "connection", role: "status" });
  const facts = h("div", {});
  const members = h("section", { id: "members", "aria-live": "polite" });
  const results = h("section", { id: "study-results" });
  const overlay = figure("overlay-plot", "The members' P–H curves on one axes: load per unit depth against specimen height, one curve per member.", "Drawn once every member has ended.");
  const downloads = h("section", { id: "downloads" });
  main.replaceChildren(
    h("p", {}, h("a", { href: "/ui/" }, "← Your jobs")),
    h("h1", {}, `${sweep ? "Sweep" : "Convergence study"} ${jobID}`),
    h("div", { class: "progress-line" }, progress, pct),
    connection,
    facts,
    members,
    results,
    sweep ? overlay : null,
    downloads,
  );
  const overlaySvg = overlay.querySelector("svg");
  let series = [];
  const drawOverlay = () => lineChart(overlaySvg, series, { xLabel: H_LABEL, yLabel: P_LABEL, invertX: true, empty: "no member curve yet" });
  if (sweep) {
    drawOverlay();
    window.addEventListener("resize", drawOverlay);
  }

  const renderFacts = (j) => {
    progress.value = j.progress ?? 0;
    pct.textContent = `${j.progress ?? 0} %`;
    const rows = [["status", h("span", { class: `status ${j.status}` }, j.status), "status"], ["members", String(j.members)]];
    if (j.message) rows.push(["message", j.message, "message"]);
    if (j.failure) rows.push(["failure", j.failure, "failure"]);
    facts.replaceChildren(dl(rows));
  };
  let memberJobs = [];
  const refreshMembers = async () => {
    memberJobs = (await getJSON(`/jobs/${encodeURIComponent(jobID)}/members`)).members;
    members.replaceChildren(jobTable(memberJobs, `The ${memberJobs.length} member jobs`));
  };

  const showResults = async () => {
    const manifest = await getJSON(`/jobs/${encodeURIComponent(jobID)}/results`);
    if (sweep) {
      const table = await getJSON(manifest.table.href);
      const fields = Object.keys(table.grids);
      results.replaceChildren(h("h2", {}, "Results"), sweepTable(table));
      const byMember = new Map(memberJobs.map((m) => [m.member, m.jobID]));
      const curves = await Promise.all(table.members.filter((r) => r.file).map(async (r) => {
        const files = await getJSON(`/jobs/${encodeURIComponent(byMember.get(r.member))}/results`);
        const ph = await getJSON(files["ph-curve"].href);
        return { name: memberLabel(r, fields), x: ph.height, y: ph.load };
      }));
      series = curves.filter((c) => c.x.length);
      drawOverlay();
      overlay.querySelector(".help").textContent = series.length ? `${series.length} curves; a member that did not complete has none.` : "The case has no P–H probe.";
    } else {
      const report = await getJSON(manifest.report.href);
      results.replaceChildren(h("h2", {}, "Verdicts"), verdicts(report));
    }
    const files = Object.fromEntries(Object.entries(STUDY_FILES).map(([k, v]) => [k, `${jobID}-${v}`]));
    downloads.replaceChildren(h("h2", {}, "Downloads"), downloadList(manifest, files));
  };

  // each status event is a change of the study (a member started or ended): members again
  const onStatus = (j) => {
    renderFacts(j);
    const ready = refreshMembers().catch((e) => (members.textContent = `Members: ${e.message}`));
    if (j.status === "successful") ready.then(showResults).catch((e) => (results.textContent = `Results: ${e.message}`));
    return TERMINAL.has(j.status);
  };
  const onState = (state) => {
    connection.textContent = state === "reconnecting" ? "Connection lost: reconnecting to the server…" : "";
    connection.dataset.state = state;
  };
  renderFacts(job);
  if (TERMINAL.has(job.status)) onStatus(job);
  else followStatus(`/jobs/${encodeURIComponent(jobID)}/events`, onStatus, { signal: new AbortController().signal, onState }).catch((e) => (connection.textContent = e.message));
}

export async function studyPage(main, jobID) {
  return studyView(main, await getJSON(`/jobs/${encodeURIComponent(jobID)}`));
}
