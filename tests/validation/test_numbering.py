"""A run keeps its elements along a Z-order curve (cem_core.ordering) and writes every result in
the case's own numbering: listing the same elements in another order, with the loads and
constraints renumbered to match, must give the same results, element by element."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

import cem_core
from cem_core.generators import expand
from cem_core.ordering import spatial_order

EL = "particles/elements"


def _listed(doc: dict, perm: np.ndarray) -> dict:
    """The case with its elements listed as perm (new element k is old perm[k])."""
    new = dict(doc)
    rank = np.argsort(perm)
    new["elements"] = [doc["elements"][int(p)] for p in perm]
    new["loads"] = [{**ld, "element": int(rank[ld["element"]])} for ld in doc["loads"]]
    new["constraints"] = [
        {**c, "elements": [int(rank[e]) for e in c["elements"]]} for c in doc["constraints"]
    ]
    return new


def _read(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        out = {k: f[f"{EL}/{k}/value"][()] for k in ("position", "velocity")}
        out.update({k: f[f"{EL}/{k}"][()] for k in ("radius", "mass")})
        out.update({f"break_{k}": f[f"events/breaks/{k}"][()] for k in ("step", "i", "j", "mode")})
        out["break_x"] = f["events/breaks/x"][()]
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_results_come_back_in_the_case_numbering(tmp_path: Path, seed: int) -> None:
    """bar-sudden (five bonded discs, both ends held, a sudden load on the middle one, bonds
    breaking) listed as given and scrambled."""
    case = cem_core.load_case("bar-sudden", ["duration=0.03"])
    doc = case.model_dump(mode="json")
    doc["elements"] = [e.model_dump(mode="json") for e in expand(case.elements)]
    perm = np.random.default_rng(seed).permutation(len(doc["elements"]))
    assert not np.array_equal(perm, np.arange(len(perm)))
    a = cem_core.run(cem_core.load_case(doc), tmp_path / "a.h5")
    b = cem_core.run(cem_core.load_case(_listed(doc, perm)), tmp_path / "b.h5")
    assert a.status == b.status == "complete"
    ra, rb = _read(tmp_path / "a.h5"), _read(tmp_path / "b.h5")
    assert len(ra["break_step"]) > 0  # the case breaks bonds: the event rows are checked too
    for key in ("radius", "mass"):
        assert np.array_equal(rb[key], ra[key][perm])
    for key in ("position", "velocity"):
        scale = np.abs(ra[key]).max()
        assert np.allclose(rb[key], ra[key][:, perm], rtol=0.0, atol=1e-12 * scale)
    # events: the same breaks, of the same pairs under their new names
    rank = np.argsort(perm)
    got = sorted(
        (int(s), int(i), int(j), int(m))
        for s, i, j, m in zip(
            rb["break_step"], rb["break_i"], rb["break_j"], rb["break_mode"], strict=True
        )
    )
    want = sorted(
        (int(s), *sorted((int(rank[i]), int(rank[j]))), int(m))
        for s, i, j, m in zip(
            ra["break_step"], ra["break_i"], ra["break_j"], ra["break_mode"], strict=True
        )
    )
    assert got == want


def test_spatial_order_keeps_touching_elements_close() -> None:
    """On a 100 x 100 lattice listed at random, the Z-order puts the four lattice neighbours of
    an element at a median distance of a few tens of places, against thousands at random."""
    rng = np.random.default_rng(3)
    ij = np.stack(np.meshgrid(np.arange(100), np.arange(100), indexing="ij"), -1).reshape(-1, 2)
    perm = rng.permutation(len(ij))
    x = ij[perm] * 0.2
    r = np.full(len(x), 0.1)
    order = spatial_order(x, r)
    assert sorted(order.tolist()) == list(range(len(x)))  # a permutation
    place = np.argsort(order)  # place[e]: where element e now sits

    def gaps(at: np.ndarray) -> float:
        where = {tuple(p): at[k] for k, p in enumerate(ij[perm])}
        d = [abs(where[(i, j)] - where[(i + 1, j)]) for i in range(99) for j in range(100)]
        return float(np.median(d))

    assert gaps(place) < 40 < 1000 < gaps(np.arange(len(x)))
