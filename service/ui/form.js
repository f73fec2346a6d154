// The submit form: an example or a JSON case file, editable, with the duration and name as
// their own fields; a 422's messages are shown beside the fields they name.

import { ApiError, postJSON } from "/ui/api.js";
import { h } from "/ui/dom.js";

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

export function submitForm(examples) {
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
