"""Hostile request bodies on a real server with no job slots: huge integers, deep nesting
and anything hypothesis puts into a case get a 4xx problem+json that names the field and the
limit, never a 5xx or a reset connection; and the quota prices integration points."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cem_core import example_case, load_case
from svc_harness import Server, submit

PROBLEM = "application/problem+json"
EXECUTE = "/processes/cem-simulation/execution"
HUGE = 10**400  # 401 digits


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(
        tmp_path_factory.mktemp("hostile"),
        env={"CEM_WORKERS": "0", "CEM_MAX_ACTIVE_JOBS_PER_OWNER": "100000"},
    ).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


def post_raw(client: httpx.Client, body: bytes) -> httpx.Response:
    return client.post(EXECUTE, content=body, headers={"content-type": "application/json"})


def problem(r: httpx.Response, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["status"] == status and doc["type"] and doc["title"]
    return doc


def deposition() -> dict[str, Any]:
    case = example_case("rebound")
    case["elements"] = {
        "generator": "deposition",
        "count": 10,
        "box": [0.0, 0.0, 2.0, 2.0],
        "sizes": [{"diameter": 0.16, "fraction": 1.0}],
    }
    return case


@pytest.mark.parametrize(
    ("field", "place"),
    [
        ("dt", lambda c: c.update(dt=HUGE)),
        ("duration", lambda c: c.update(duration=HUGE)),
        ("elements.count", lambda c: c["elements"].update(count=HUGE)),
        ("elements.count", lambda c: c["elements"].update(count=-HUGE)),
        ("seed", lambda c: c.update(seed=HUGE)),
    ],
)
def test_a_huge_integer_names_its_field(client: httpx.Client, field: str, place: Any) -> None:
    case = deposition()
    load_case(case)  # the case is valid before the number goes in
    place(case)
    value = case["elements"]["count"] if field == "elements.count" else case[field]
    doc = problem(submit(client, case), 422)
    assert doc["limit"] == "max_json_number_chars" and doc["allowed"] == 64
    assert doc["requested"] == len(str(value))
    assert [e["field"] for e in doc["errors"]] == [f"inputs.case.{field}"], doc


@pytest.mark.parametrize("depth", [33, 500, 900, 5000, 100_000])
def test_deep_nesting_is_refused_before_parsing(client: httpx.Client, depth: int) -> None:
    for opener, closer in ((b"[", b"]"), (b'{"a":', b"}")):
        inner = opener * depth + (b"1" if opener != b"[" else b"") + closer * depth
        doc = problem(post_raw(client, b'{"inputs": {"case": ' + inner + b"}}"), 422)
        assert doc["limit"] == "max_json_depth" and doc["allowed"] == 32
        assert doc["requested"] == depth + 2, doc
    assert client.get("/ready").status_code == 200


def test_nesting_at_the_limit_reaches_validation(client: httpx.Client) -> None:
    """32 levels pass the guard (the case then fails validation, naming the field); 33 not."""
    case = json.dumps(example_case("rebound"))[:-1]
    body = '{"inputs": {"case": ' + case + ', "bogus": ' + "[" * 29 + "]" * 29 + "}}}"
    doc = problem(post_raw(client, body.encode()), 422)
    assert "limit" not in doc and any("bogus" in e["field"] for e in doc["errors"]), doc
    body = '{"inputs": {"case": ' + case + ', "bogus": ' + "[" * 30 + "]" * 30 + "}}}"
    assert problem(post_raw(client, body.encode()), 422)["limit"] == "max_json_depth"


def test_numbers_inside_strings_are_not_numbers(client: httpx.Client) -> None:
    case = example_case("rebound")
    case["name"] = "1" * 1000 + "[" * 1000
    r = submit(client, case)
    assert r.status_code == 201, r.text
    client.delete(f"/jobs/{r.json()['jobID']}")


# -- property-based: anything in any field -------------------------------------------------

OUTER = 3  # the body, inputs and case objects around every field


def _nested(depth: int, kind: str) -> tuple[str, int]:
    """Raw JSON text nested ``depth`` deep, and that depth."""
    if kind == "list":
        return "[" * depth + "]" * depth, depth
    return '{"k": ' * depth + "0" + "}" * depth, depth


LEAVES = st.one_of(
    st.integers(),
    st.integers(min_value=10**15, max_value=10**4000).map(lambda v: v * (-1) ** (v % 2)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.booleans(),
    st.none(),
    st.builds(_nested, st.integers(1, 6000), st.sampled_from(["list", "dict"])),
)


def _paths(obj: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, (*prefix, i))
    return out


BASES = [example_case("rebound"), example_case("uniaxial-type1"), deposition()]
MARK = "\u0001hostile\u0001"


@st.composite
def hostile_bodies(draw: st.DrawFn) -> tuple[bytes, Any, int]:
    """(body, the value put in, the nesting depth of the body): the value replaces one
    field of an example case, or (one time in ten) is the whole body."""
    leaf = draw(LEAVES)
    text, depth = leaf if isinstance(leaf, tuple) else (json.dumps(leaf), 0)
    if draw(st.integers(0, 9)) == 0:
        return text.encode(), leaf, depth
    case = json.loads(json.dumps(draw(st.sampled_from(BASES))))
    path = draw(st.sampled_from(_paths(case)))
    target = case
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = MARK
    body = json.dumps({"inputs": {"case": case}}).replace(json.dumps(MARK), text)
    return body.encode(), leaf, depth + OUTER + len(path) - 1


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(drawn=hostile_bodies())
def test_no_hostile_value_gets_a_server_error(
    client: httpx.Client, drawn: tuple[bytes, Any, int]
) -> None:
    body, leaf, depth = drawn
    r = post_raw(client, body)
    assert r.status_code < 500, r.text
    if r.status_code == 201:
        client.delete(f"/jobs/{r.json()['jobID']}")
        return
    doc = problem(r, r.status_code)
    assert 400 <= r.status_code < 500
    if depth > 32:
        assert doc["limit"] == "max_json_depth" and doc["requested"] == depth, doc
    elif isinstance(leaf, int) and len(str(leaf)) > 64:
        assert doc["limit"] == "max_json_number_chars", doc
        assert doc["errors"][0]["field"].startswith(("inputs.case.", "body")), doc


# -- the price of integration points ----------------------------------------------------


def test_sampled_points_are_priced(server_factory: Any) -> None:
    """One case, exact and sampled: the estimate is per point, so a server whose quota holds
    the exact case refuses it with 100,000 points (the limit, allowed and requested named)."""
    from cem_core import estimate_cost

    exact = example_case("rebound")
    exact.update(duration=0.5, output={"every": 1000})  # 20,000 steps, 21 samples
    sampled = {**exact, "integration": "sampled", "integration_points": 100_000}
    priced = {
        k: estimate_cost(load_case(c))["element_steps"]
        for k, c in (("exact", exact), ("sampled", sampled))
    }
    assert priced["sampled"] > 100 * priced["exact"]
    quota = 10 * priced["exact"]
    server = server_factory(env={"CEM_WORKERS": "0", "CEM_MAX_ELEMENT_STEPS": str(quota)})
    with server.client() as c:
        assert submit(c, exact).status_code == 201
        doc = problem(submit(c, sampled), 422)
        assert doc["limit"] == "max_element_steps" and doc["allowed"] == quota
        assert doc["requested"] == priced["sampled"] > quota
        small = {**sampled, "integration_points": 16}
        assert submit(c, small).status_code == 201  # a few points cost little more
