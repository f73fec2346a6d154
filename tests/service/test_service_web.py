"""The web page in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``,
driven by Selenium) against a real ``cem serve`` with two owners' tokens: sign in, the job
list, a case file submitted through the form and watched to 100 %, the P-H curve and the
specimen drawn (the live view growing while the job runs, over HTTP too), a bad case's
messages next to their fields (by keyboard), another owner's job not shown, the stream
picked up again after the server restarts, and screenshots at 1280 x 800 and at a phone's
width. The HTML negotiation is checked over HTTP.

Set ``CEM_WEB_FIGURES=docs/figures`` to write the screenshots there."""

from __future__ import annotations

import json
import os
import shutil
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from cem_core import example_case
from cem_core.examples import uniaxial
from svc_harness import Server, submit, wait_for, wait_status

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
PHONE = (390, 844)


def ph_case() -> dict[str, Any]:
    """Type 1 on 24 discs, compressed for about 0.25 s (10,000 steps, sampled every 20)."""
    return {**uniaxial(1, count=24), "duration": 0.5, "name": "web-type1", "output": {"every": 20}}


def tokens_for(data: Path, owners: tuple[str, ...]) -> dict[str, str]:
    from cem_service.db import Database
    from cem_service.tokens import TokenStore

    data.mkdir(parents=True, exist_ok=True)
    db = Database(data / "jobs.sqlite3")
    try:
        return {o: TokenStore(db).create(owner=o) for o in owners}
    finally:
        db.close()


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    data = tmp_path_factory.mktemp("web")
    tokens = tokens_for(data, ("alice", "bob"))
    # live views 20 times a second: a short job still shows its curve growing
    server = Server(data, env={"CEM_WORKERS": "1", "CEM_LIVE_INTERVAL_S": "0.05"}).start()
    yield {"server": server, "tokens": tokens, "data": data}
    server.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if CHROMIUM is None or DRIVER is None:
        pytest.skip(
            "no headless Chromium here: install Debian's 'chromium' and 'chromium-driver' "
            "(apt-get install -y chromium chromium-driver; .ci/run does when it runs as root)"
        )
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium (the 'test' extra) is not installed"
    )
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"):
        opts.add_argument(arg)
    opts.add_argument("--window-size=1280,800")
    driver = webdriver.Chrome(options=opts, service=Service(executable_path=DRIVER))
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


# -- browser helpers ------------------------------------------------------------------------
def by_id(driver: Any, element_id: str) -> Any:
    from selenium.webdriver.common.by import By

    return wait_for(
        lambda: next(iter(driver.find_elements(By.ID, element_id)), None),
        30,
        what=f"#{element_id} on {driver.current_url}",
    )


def text_of(driver: Any, element_id: str) -> str:
    return str(
        driver.execute_script(f"return document.getElementById({element_id!r})?.textContent || ''")
    )


def sign_in(driver: Any, url: str, token: str) -> None:
    driver.get(url + "/ui/")
    driver.execute_script("sessionStorage.clear()")
    driver.get(url + "/ui/")
    field = by_id(driver, "token")
    field.send_keys(token)
    field.submit()
    by_id(driver, "submit-form")


def job_id_from(driver: Any) -> str:
    wait_for(lambda: "/jobs/" in driver.current_url, 30, what="the job's page")
    return str(driver.current_url.rstrip("/").rsplit("/", 1)[-1])


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def screenshot(driver: Any, size: tuple[int, int], out: Path) -> Path:
    """The page at ``size`` (the viewport, CSS pixels), as a PNG; no sideways scrolling."""
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": size[0] < 600},
    )
    time.sleep(0.5)  # the plots redraw for the new width on "resize"
    driver.execute_script("window.dispatchEvent(new Event('resize'))")
    overflow = driver.execute_script(
        "return document.documentElement.scrollWidth - document.documentElement.clientWidth"
    )
    assert overflow <= 0, f"the page scrolls sideways by {overflow} px at width {size[0]}"
    driver.save_screenshot(str(out))
    driver.execute_cdp_cmd("Emulation.clearDeviceMetricsOverride", {})
    return out


# -- the tests ------------------------------------------------------------------------------
def test_sign_in_shows_the_job_list(site: dict[str, Any], browser: Any) -> None:
    url = site["server"].url
    browser.get(url + "/ui/")
    browser.execute_script("sessionStorage.clear()")
    browser.get(url + "/ui/")
    field = by_id(browser, "token")
    field.send_keys("not-a-token")
    field.submit()
    wait_for(lambda: "refused" in text_of(browser, "token-error"), 30, what="the refusal")
    assert browser.execute_script("return sessionStorage.getItem('cem.token')") is None
    sign_in(browser, url, site["tokens"]["alice"])
    assert "No jobs yet" in text_of(browser, "job-list")
    # the token is in the tab's storage, never in an address
    assert site["tokens"]["alice"] not in browser.current_url
    options = browser.execute_script(
        "return [...document.querySelectorAll('#example option')].map(o => o.value)"
    )
    assert {"rebound", "uniaxial-type1"} <= set(options)


def test_a_case_file_submitted_runs_to_100_percent_with_its_curve(
    site: dict[str, Any], browser: Any, tmp_path: Path
) -> None:
    url, tokens = site["server"].url, site["tokens"]
    sign_in(browser, url, tokens["alice"])
    case_file = tmp_path / "type1.json"
    case_file.write_text(json.dumps(ph_case()))
    by_id(browser, "casefile").send_keys(str(case_file))
    wait_for(
        lambda: (
            "web-type1" in browser.execute_script("return document.getElementById('case').value")
        ),
        30,
        what="the file in the form",
    )
    by_id(browser, "submit-form").submit()
    job_id = job_id_from(browser)
    # while it runs: the live view's curve grows, and the page draws it before the end
    live_lengths: list[int] = []
    drawn_while_running: list[int] = []
    with site["server"].client(tokens["alice"]) as c:

        def finished() -> bool:
            r = c.get(f"/jobs/{job_id}/live")
            if r.status_code == 200:
                live_lengths.append(len(r.json()["ph"]["load"]))
                assert r.json()["interval_s"] == 0.05  # the page refreshes as often
            else:
                assert r.status_code == 404 and r.json()["type"].endswith("result-not-ready")
            status, points, discs = browser.execute_script(
                "return [document.getElementById('status')?.textContent,"
                " Number(document.getElementById('ph-plot')?.dataset.points || 0),"
                " Number(document.getElementById('specimen')?.dataset.discs || 0)]"
            )
            if status == "running" and points:
                drawn_while_running.append(points)
                assert discs == 24  # the live specimen, drawn with the curve
            return text_of(browser, "progress-text") == "100 %"

        wait_for(finished, 600, interval=0.2, what="100 %")
        wait_for(lambda: text_of(browser, "status") == "successful", 60, what="successful")
        assert c.get(f"/jobs/{job_id}/live").status_code == 404  # ended: read the outputs
    grown = sorted(set(n for n in live_lengths if n))
    assert len(grown) >= 2, f"the live P-H curve did not grow: {live_lengths}"
    assert drawn_while_running, "the page drew no curve while the job ran"
    # the curve: a polyline of the job's samples, axes labelled with units
    with site["server"].client(tokens["alice"]) as c:
        ph = c.get(f"/jobs/{job_id}/results/ph-curve").json()
        n_discs = len(c.get(f"/jobs/{job_id}/results/snapshot").json()["discs"]["r"])
    assert len(ph["load"]) > 10
    wait_for(lambda: text_of(browser, "peak-load"), 30, what="the summary")  # results drawn
    points = browser.execute_script(
        "return Number(document.getElementById('ph-plot').dataset.points)"
    )
    assert points == sum(v is not None for v in ph["load"])
    labels = browser.execute_script(
        "return [...document.querySelectorAll('#ph-plot .axis-label')].map(t => t.textContent)"
    )
    assert labels == ["H, specimen height [cm]", "P, load per unit depth [dyn/cm]"]
    circles = browser.execute_script("return document.querySelectorAll('#specimen circle').length")
    assert circles == n_discs == 24
    assert text_of(browser, "peak-load").endswith("dyn/cm")
    hrefs = browser.execute_script(
        "return [...document.querySelectorAll('#downloads a')].map(a => a.getAttribute('href'))"
    )
    assert f"/jobs/{job_id}/results/trajectory" in hrefs
    out = Path(os.environ.get("CEM_WEB_FIGURES") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    wide = screenshot(browser, (1280, 800), out / "web_job.png")
    phone = screenshot(browser, PHONE, out / "web_job_phone.png")
    assert png_size(wide) == (1280, 800) and png_size(phone) == PHONE


def test_a_bad_case_is_answered_next_to_its_field_by_keyboard(
    site: dict[str, Any], browser: Any
) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    url = site["server"].url
    sign_in(browser, url, site["tokens"]["alice"])
    by_id(browser, "example").send_keys("rebound")  # typing picks the option, as a user would
    wait_for(
        lambda: (
            '"rebound"' in browser.execute_script("return document.getElementById('case').value")
        ),
        30,
        what="the example in the form",
    )
    for _ in range(10):  # Tab from the example to the duration field
        if browser.execute_script("return document.activeElement.id") == "duration":
            break
        ActionChains(browser).send_keys(Keys.TAB).perform()
    assert browser.execute_script("return document.activeElement.id") == "duration"
    ActionChains(browser).send_keys("-1", Keys.ENTER).perform()
    wait_for(lambda: "greater than 0" in text_of(browser, "duration-error"), 30, what="422")
    assert by_id(browser, "duration").get_attribute("aria-invalid") == "true"
    assert browser.execute_script("return document.activeElement.id") == "duration"
    assert "/jobs/" not in browser.current_url
    # a field inside the case: named next to the case text
    case = example_case("rebound")
    case["contacts"]["element_element"]["kn"] = -5
    browser.execute_script(
        "document.getElementById('case').value = arguments[0];"
        "document.getElementById('duration').value = ''",
        json.dumps(case),
    )
    by_id(browser, "submit-form").submit()
    wait_for(
        lambda: "contacts.element_element.kn" in text_of(browser, "case-error"), 30, what="422"
    )
    assert "greater than 0" in text_of(browser, "case-error")
    assert text_of(browser, "duration-error") == ""


def test_another_owners_job_is_not_shown(site: dict[str, Any], browser: Any) -> None:
    url, tokens = site["server"].url, site["tokens"]
    with site["server"].client(tokens["alice"]) as alice:
        theirs = alice.get("/jobs").json()["jobs"]
    assert theirs, "alice has a job from the earlier test"
    sign_in(browser, url, tokens["bob"])
    listing = text_of(browser, "job-list")
    assert all(j["jobID"] not in listing for j in theirs)
    browser.get(f"{url}/jobs/{theirs[0]['jobID']}")
    assert "no job" in by_id(browser, "not-found").text.lower()
    assert browser.execute_script("return document.querySelectorAll('#ph-plot').length") == 0


def test_the_stream_reconnects_when_the_server_restarts(site: dict[str, Any], browser: Any) -> None:
    server: Server = site["server"]
    token = site["tokens"]["bob"]
    case = example_case("rebound")
    case["duration"] = 2.0  # 80,000 steps: seconds of wall time
    with server.client(token) as c:
        job_id = submit(c, case).json()["jobID"]
        wait_status(c, job_id, ("running",))
    sign_in(browser, server.url, token)
    browser.get(f"{server.url}/jobs/{job_id}")
    wait_for(
        lambda: (
            browser.execute_script("return document.getElementById('connection')?.dataset.state")
            == "live"
        ),
        30,
        what="live",
    )
    server.kill()  # at once: a graceful stop would let the job finish over the open stream
    wait_for(
        lambda: (
            browser.execute_script("return document.getElementById('connection').dataset.state")
            == "reconnecting"
        ),
        30,
        what="the page to notice",
    )
    assert "reconnecting" in text_of(browser, "connection").lower()
    server.start()
    wait_for(lambda: text_of(browser, "status") == "successful", 180, what="success after restart")
    assert text_of(browser, "progress-text") == "100 %"
    assert text_of(browser, "connection") == ""


def test_a_browser_gets_html_where_clients_get_json(site: dict[str, Any]) -> None:
    url = site["server"].url
    html = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"
    for path in ("/", "/conformance", "/processes", "/processes/cem-simulation", "/jobs"):
        r = httpx.get(url + path, headers={"Accept": html})
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        assert '<script type="module" src="/ui/app.js">' in r.text
        assert (
            "Accept" in r.headers["vary"]
            and "script-src 'self'" in r.headers["content-security-policy"]
        )
        for accept in ("*/*", "application/json", "text/html;q=0.5,application/json"):
            r = httpx.get(url + path, headers={"Accept": accept})
            assert not r.headers["content-type"].startswith("text/html"), (path, accept)
            assert "Accept" in r.headers["vary"]
    # the page holds no data: /jobs as JSON still wants the token
    assert httpx.get(url + "/jobs", headers={"Accept": "application/json"}).status_code == 401
    r = httpx.get(url + "/ui/app.js")
    assert r.status_code == 200 and "javascript" in r.headers["content-type"]


def test_a_sweeps_page_shows_its_members_and_their_overlay(
    site: dict[str, Any], browser: Any
) -> None:
    from selenium.webdriver.common.by import By
    from tests.unit.test_cli import STACK  # two bonded discs pressed by a wall: a P-H probe

    url, alice = site["server"].url, site["tokens"]["alice"]
    grids = {"contacts.element_element.cohesion": [0, 1e5], "dt": [2.5e-5, 1e-3]}
    with site["server"].client(alice) as c:
        r = c.post(
            "/processes/cem-sweep/execution", json={"inputs": {"case": STACK, "grids": grids}}
        )
        assert r.status_code == 201, r.text
        job_id = r.json()["jobID"]
    sign_in(browser, url, alice)
    browser.get(f"{url}/jobs/{job_id}")
    wait_for(lambda: text_of(browser, "status") == "successful", 300, what="the sweep's end")
    assert text_of(browser, "progress-text") == "100 %"

    def rows(selector: str) -> list[str]:
        # read at once: the page redraws the tables on each change of the study
        return list(
            browser.execute_script(
                "return [...document.querySelectorAll(arguments[0])].map(e => e.textContent)",
                selector,
            )
        )

    # the member table: each member job with its status, linked to its own page
    members = wait_for(
        lambda: len(rows("#members tbody tr")) == 4 and rows("#members tbody tr"), 30
    )
    assert sum("successful" in m for m in members) == 2 and sum("failed" in m for m in members) == 2
    # the sweep's table, and the overlay: one curve per complete member, axes with units
    table = wait_for(lambda: rows("#sweep-table tbody tr"), 60, what="the sweep's table")
    assert [("complete" in t, "invalid" in t) for t in table] == [(True, False), (False, True)] * 2
    wait_for(
        lambda: (
            browser.execute_script(
                "return document.querySelectorAll('#overlay-plot polyline.curve').length"
            )
            == 2
        ),
        60,
        what="two curves in the overlay",
    )
    assert (
        int(browser.execute_script("return document.getElementById('overlay-plot').dataset.points"))
        > 10
    )
    labels = rows("#overlay-plot text.axis-label")
    assert "H, specimen height [cm]" in labels and "P, load per unit depth [dyn/cm]" in labels
    legend = rows("#overlay-plot text.legend")
    assert legend == ["cohesion=0, dt=0.000025", "cohesion=100000, dt=0.000025"], legend
    # a member's page links back to its study
    first = browser.find_element(By.CSS_SELECTOR, "#members tbody tr a")
    first.click()
    link = by_id(browser, "study-link")
    assert link.get_attribute("href").endswith(f"/jobs/{job_id}")
    # the member list as a page of its own, by content negotiation
    html = "text/html,application/xhtml+xml;q=0.9,*/*;q=0.8"
    r = httpx.get(f"{url}/jobs/{job_id}/members", headers={"Accept": html})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    if os.environ.get("CEM_WEB_FIGURES"):
        browser.get(f"{url}/jobs/{job_id}")
        wait_for(lambda: rows("#sweep-table tbody tr"), 60, what="the sweep's table")
        screenshot(browser, (1280, 800), Path(os.environ["CEM_WEB_FIGURES"]) / "web_sweep.png")
