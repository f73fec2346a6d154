// The page's views: sign-in, the job list with the submit form, and any other OGC document
// (landing page, conformance, processes) as headings, links and JSON.

import { ApiError, download, getJSON, setToken } from "/ui/api.js";
import { TERMINAL, fmtTime, h, progressBar, seconds } from "/ui/dom.js";
import { submitForm } from "/ui/form.js";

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


// ---- job list ----------------------------------------------------------------------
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

// The links of a results manifest, each saved under `files[output]` (else the output's
// name); a JSON output's CSV alternate as well. Fetched with the token, saved from memory.
export function downloadList(manifest, files) {
  const item = (href, file, type, size) =>
    h("li", {}, h("a", { href, download: file, onclick: (ev) => { ev.preventDefault(); download(href, file).catch((e) => alert(e.message)); } }, file), ` (${type}, ${size} bytes)`);
  return h("ul", {}, Object.entries(manifest).flatMap(([name, ref]) => [
    item(ref.href, files[name] || name, ref.type, ref.size),
    ...(ref.alternates || []).map((alt) => item(`${ref.href}?f=csv`, (files[name] || name).replace(/\.json$/, ".csv"), alt.type, alt.size)),
  ]));
}
