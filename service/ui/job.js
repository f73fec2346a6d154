// A job's page: progress from its event stream, the P-H curve and the specimen drawn as
// they grow (the live view), then the summary and the downloads.

import { ApiError, followStatus, getJSON } from "/ui/api.js";
import { TERMINAL, dl, figure, fmtNum, fmtTime, h, progressBar, seconds } from "/ui/dom.js";
import { H_LABEL, P_LABEL, drawSpecimen, lineChart } from "/ui/plot.js";
import { studyView } from "/ui/study.js";
import { downloadList } from "/ui/views.js";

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
  if (job.members) return studyView(main, job); // a sweep or a ladder: its own page
  const progress = progressBar(job.progress ?? 0, "progress");
  const pct = h("span", { id: "progress-text" }, `${job.progress ?? 0} %`);
  const connection = h("p", { id: "connection", role: "status" });
  const facts = h("div", {});
  const ph = figure("ph-plot", "P–H curve: load per unit depth against specimen height (height falls to the right as the platen moves down).", "No samples yet.");
  const snap = figure("specimen", "The specimen at the latest frame: discs, walls (dashed: switched off), contacts broken in tension (red).", "No frame yet.");
  const summary = h("section", { id: "summary" });
  const downloads = h("section", { id: "downloads" });
  const up = job.parentID
    ? h("a", { href: `/jobs/${encodeURIComponent(job.parentID)}`, id: "study-link" }, `← Its study (member ${job.member})`)
    : h("a", { href: "/ui/" }, "← Your jobs");
  main.replaceChildren(
    h("p", {}, up),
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
  let liveEvery = 1000; // [ms] the server's rewrite interval, once a live view has said it
  const refreshLive = async () => {
    if (liveBusy || Date.now() - liveAt < liveEvery) return;
    liveBusy = true;
    liveAt = Date.now();
    try {
      const live = await getJSON(`/jobs/${encodeURIComponent(jobID)}/live`);
      if (live.interval_s > 0) liveEvery = 1000 * live.interval_s;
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
    // saved under the names the server gives them (<job>-<file>): the XDMF sidecar refers to
    // the trajectory by that name
    const stem = { trajectory: "trajectory.h5", "trajectory-xdmf": "trajectory.xmf", "ph-curve": "ph-curve.json", events: "events.json", summary: "summary.json", snapshot: "snapshot.json" };
    const files = Object.fromEntries(Object.entries(stem).map(([k, v]) => [k, `${job.jobID}-${v}`]));
    downloads.replaceChildren(h("h2", {}, "Downloads"), downloadList(manifest, files));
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
