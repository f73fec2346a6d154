// The page's router: the server answers every HTML request of an OGC route (and /ui/) with
// this one page, and the path picks the view. A study's page is /jobs/{id} of a study (the
// job view hands over) and /jobs/{id}/members.

import { ApiError, getJSON, setToken, token } from "/ui/api.js";
import { h } from "/ui/dom.js";
import { jobView } from "/ui/job.js";
import { studyPage } from "/ui/study.js";
import { documentView, jobListView, signInView } from "/ui/views.js";

const ROUTES = [
  [/^\/(ui\/?|jobs\/?)$/, (main) => jobListView(main)],
  [/^\/jobs\/([^/]+)\/?$/, (main, m) => jobView(main, decodeURIComponent(m[1]))],
  [/^\/jobs\/([^/]+)\/members\/?$/, (main, m) => studyPage(main, decodeURIComponent(m[1]))],
];

function signOutButton() {
  const nav = document.getElementById("account");
  nav.replaceChildren();
  if (token()) {
    nav.append(
      h("button", { type: "button", id: "signout", onclick: () => { setToken(null); location.reload(); } }, "Sign out"),
    );
  }
}

async function show() {
  const main = document.getElementById("view");
  signOutButton();
  const path = location.pathname;
  const route = ROUTES.map(([re, view]) => [path.match(re), view]).find(([m]) => m);
  try {
    if (route) await route[1](main, route[0]);
    else await documentView(main, path + location.search);
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) {
      signInView(main, token() ? "The server refused the token: sign in again." : "", show);
      setToken(null);
      return;
    }
    main.replaceChildren(h("h1", {}, "Error"), h("p", { role: "alert" }, err.message));
  }
}

// Ask once whether the server wants a token (a server without authentication does not).
getJSON("/jobs?limit=1")
  .then(show)
  .catch((err) => {
    if (err instanceof ApiError && err.status === 401) signInView(document.getElementById("view"), token() ? "The server refused the token: sign in again." : "", show);
    else show();
  });
