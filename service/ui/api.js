// The service's HTTP API as the page uses it: the bearer token (kept in sessionStorage,
// never in a URL), JSON requests with problem+json errors, downloads, and the job's
// server-sent events read through fetch (EventSource cannot send an Authorization header).

const TOKEN_KEY = "cem.token";

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(value) {
  if (value) sessionStorage.setItem(TOKEN_KEY, value);
  else sessionStorage.removeItem(TOKEN_KEY);
}

function headers(extra = {}) {
  const t = token();
  return t ? { ...extra, Authorization: `Bearer ${t}` } : extra;
}

// An HTTP error with the server's problem document (RFC 9457) when it sent one.
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem?.detail || problem?.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

async function failure(r) {
  let problem = null;
  try {
    problem = await r.json();
  } catch {
    problem = null;
  }
  return new ApiError(r.status, problem);
}

export async function getJSON(path, options = {}) {
  const r = await fetch(path, {
    ...options,
    headers: headers({ Accept: "application/json", ...(options.headers || {}) }),
    cache: "no-store",
  });
  if (!r.ok) throw await failure(r);
  return r.json();
}

export async function postJSON(path, body) {
  const r = await fetch(path, {
    method: "POST",
    headers: headers({ Accept: "application/json", "Content-Type": "application/json" }),
    body: JSON.stringify(body),
  });
  if (!r.ok) throw await failure(r);
  return r.json();
}

// Save a result file: fetched with the token (a plain link could not send it).
export async function download(href, filename) {
  const r = await fetch(href, { headers: headers() });
  if (!r.ok) throw await failure(r);
  const url = URL.createObjectURL(await r.blob());
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

const sleep = (ms, signal) =>
  new Promise((resolve) => {
    const timer = setTimeout(resolve, ms);
    signal?.addEventListener("abort", () => {
      clearTimeout(timer);
      resolve();
    });
  });

// Parse text/event-stream lines (WHATWG HTML, "server-sent events") into events.
class EventParser {
  constructor(onEvent) {
    this.onEvent = onEvent;
    this.buffer = "";
    this.reset();
  }
  reset() {
    this.event = "";
    this.data = [];
    this.id = null;
    this.retry = null;
  }
  push(chunk) {
    this.buffer += chunk;
    const lines = this.buffer.split("\n");
    this.buffer = lines.pop();
    for (const raw of lines) this.line(raw.endsWith("\r") ? raw.slice(0, -1) : raw);
  }
  line(line) {
    if (line === "") {
      if (this.data.length) {
        this.onEvent({
          event: this.event || "message",
          data: this.data.join("\n"),
          id: this.id,
          retry: this.retry,
        });
      }
      this.reset();
      return;
    }
    if (line.startsWith(":")) return;
    const colon = line.indexOf(":");
    const field = colon < 0 ? line : line.slice(0, colon);
    let value = colon < 0 ? "" : line.slice(colon + 1);
    if (value.startsWith(" ")) value = value.slice(1);
    if (field === "event") this.event = value;
    else if (field === "data") this.data.push(value);
    else if (field === "id") this.id = value;
    else if (field === "retry" && /^\d+$/.test(value)) this.retry = Number(value);
  }
}

// Follow a job's status stream until onStatus returns true (a terminal status) or the
// signal aborts. A dropped stream or a server that is down (restarting) is retried with
// Last-Event-ID after the server's retry delay, doubling up to 10 s while it keeps failing;
// onState("live" | "reconnecting") tells the page. 401 and 404 end it with an ApiError.
export async function followStatus(path, onStatus, { signal, onState = () => {} } = {}) {
  let lastId = null;
  let retry = 1000;
  let failures = 0;
  while (!signal?.aborted) {
    let finished = false;
    try {
      const extra = { Accept: "text/event-stream" };
      if (lastId !== null) extra["Last-Event-ID"] = lastId;
      const r = await fetch(path, { headers: headers(extra), signal, cache: "no-store" });
      if (r.status === 401 || r.status === 404) throw await failure(r);
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      onState("live");
      failures = 0;
      const parser = new EventParser((ev) => {
        if (ev.id !== null) lastId = ev.id;
        if (ev.retry !== null) retry = ev.retry;
        if (ev.event === "status" && onStatus(JSON.parse(ev.data))) finished = true;
      });
      const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
      while (!finished) {
        const { value, done } = await reader.read();
        if (done) break;
        parser.push(value);
      }
      if (finished) {
        reader.cancel().catch(() => {});
        return;
      }
    } catch (err) {
      if (signal?.aborted) return;
      if (err instanceof ApiError) throw err;
    }
    onState("reconnecting");
    await sleep(Math.min(retry * 2 ** failures, 10000), signal);
    failures += 1;
  }
}
