"""Element domains: the tables' layout by domain, its blocks, and the threads' tasks."""

from __future__ import annotations

import numpy as np
import pytest

from cem_core.contact.layout import FLAG_ACTIVE, H_FLAGS, N_PARAMS, pack_params
from cem_core.dynamics.contacts import ROW_BLOCK, ROW_WORK
from cem_core.dynamics.domains import (
    DOMAIN,
    ELEMENT_COST,
    IDLE_COST,
    domain_blocks,
    domain_tasks,
    n_domains,
    task_domains,
)
from cem_core.dynamics.system import Loads, Simulation, Walls
from cem_core.dynamics.tables import rows_array


def _packing(side: int, seed: int, parallel: bool = False, walls: bool = False) -> Simulation:
    """A shaken square lattice of side**2 discs in Z-order, pressed together: contacts and
    idle rows in every domain. With ``walls``, under gravity, on a base between two side
    walls, the right one moving in, and with loads on a few discs."""
    from cem_core.ordering import spatial_order

    rng = np.random.default_rng(seed)
    col, row = np.meshgrid(np.arange(side), np.arange(side))
    x = np.stack([col, row], -1).reshape(-1, 2) * 0.199 + rng.normal(0.0, 0.002, (side**2, 2))
    r = np.full(side**2, 0.1)
    x = x[spatial_order(x, r)]
    n = len(x)
    prm = pack_params(dict(kn=1e7, ks=0.25e7, zeta_n=0.5, zeta_s=0.5, mu=0.3, cohesion=0.0))
    scene: dict = {"pw": np.zeros((1, 0, N_PARAMS))}
    if walls:
        right = 0.199 * (side - 1) + 0.098  # pressing into the last column
        scene = {
            "walls": Walls(
                ["base", "left", "right"],
                np.array([[0.0, -0.098], [-0.098, 0.0], [right, 0.0]]),
                np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]]),
                np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]),
                np.full(3, np.inf),
                np.array([[0.0, 0.0], [0.0, 0.0], [-20.0, 0.0]]),
                np.ones(3, np.int64),
            ),
            "pw": np.tile(prm, (1, 3, 1)),
            "gravity": (0.0, -980.0),
            "loads": Loads(
                np.array([n - 1, 5, n // 2, 5]),
                rng.normal(0.0, 1e4, (4, 3)),
                np.array([0.0, 0.0, 1e-4, 0.0]),
                np.array([0.0, 1e-4, 0.0, 0.0]),
            ),
        }
    return Simulation(
        x=x,
        radius=r,
        density=np.full(n, 2.5),
        species=np.zeros(n, np.int64),
        pp=prm.reshape(1, 1, -1),
        dt=2e-6,
        v=rng.normal(0.0, 30.0, (n, 2)),
        parallel=parallel,
        **scene,
    )


def test_a_table_lists_its_rows_domain_by_domain_active_first() -> None:
    sim = _packing(40, 1)  # 1,600 discs: 7 domains
    assert sim.advance(100) == 0 and sim.rebuilds > 1
    sim.rebuild()  # as a rebuild leaves it: which rows are active changes as they step
    p = sim.pairs
    keys, a = p.keys, p.a
    active = (p.hist[:, H_FLAGS].astype(np.int64) & FLAG_ACTIVE) != 0
    n_dom = n_domains(len(sim.x))
    assert len(p.dom_split) == n_dom and p.dom_start[0] == 0 and p.dom_start[-1] == len(a)
    for d in range(n_dom):
        lo, mid, hi = p.dom_start[d], p.dom_split[d], p.dom_start[d + 1]
        assert lo < mid < hi  # contacts and idle rows in each
        assert np.all(a[lo:hi] // DOMAIN == d)
        assert np.all(active[lo:mid]) and not active[mid:hi].any()
        assert np.all(np.diff(keys[lo:mid]) > 0) and np.all(np.diff(keys[mid:hi]) > 0)


def test_blocks_never_reach_into_the_next_domain() -> None:
    dom_start = np.array([0, 0, 600, 856, 857, 1300], np.int64)  # an empty domain first
    blk_start, dom_blk = domain_blocks(dom_start)
    assert dom_blk.tolist() == [0, 0, 3, 4, 5, 7]
    assert blk_start.tolist() == [0, 256, 512, 600, 856, 857, 1113, 1300]
    for d in range(len(dom_start) - 1):
        for b in range(dom_blk[d], dom_blk[d + 1]):
            assert dom_start[d] <= blk_start[b] < blk_start[b + 1] <= dom_start[d + 1]
            assert blk_start[b + 1] - blk_start[b] <= ROW_BLOCK


@pytest.mark.parametrize("n_tasks", [1, 2, 3, 5])
def test_tasks_are_runs_of_whole_domains_of_about_equal_cost(n_tasks: int) -> None:
    rng = np.random.default_rng(n_tasks)
    n = 11 * DOMAIN + 77  # 12 domains, the table reaching 10 of them
    rows = rng.integers(200, 700, 10)
    dom_start = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
    dom_split = (dom_start[:-1] + rng.integers(0, 200, 10)).astype(np.int64)
    _, dom_blk = domain_blocks(dom_start)
    blk_bounds, el_bounds = domain_tasks(dom_start, dom_split, dom_blk, n, n_tasks)
    assert el_bounds[0] == 0 and el_bounds[-1] == n and blk_bounds[0] == 0
    assert blk_bounds[-1] == dom_blk[-1] and np.all(np.diff(el_bounds) >= 0)
    cost = [
        ELEMENT_COST * (min(n, (d + 1) * DOMAIN) - d * DOMAIN)
        + (
            (dom_split[d] - dom_start[d]) + IDLE_COST * (dom_start[d + 1] - dom_split[d])
            if d < 10
            else 0.0
        )
        for d in range(12)
    ]
    for t in range(n_tasks):
        cut = el_bounds[t] // DOMAIN
        assert el_bounds[t] == cut * DOMAIN  # a domain boundary
        assert blk_bounds[t] == dom_blk[min(cut, 10)]  # the blocks of the same domains
        end = n_domains(el_bounds[t + 1])
        task_cost = sum(cost[cut:end])
        assert abs(task_cost - sum(cost) / n_tasks) <= max(cost)  # within a domain of its share


def test_a_task_past_a_heavy_last_domain_is_empty() -> None:
    """Three tasks over three domains whose last holds nearly all the rows: the cut after the
    second task falls at n, inside the last domain, and the third task has no domain at all
    (it used to run the last domain a second time)."""
    n = 2 * DOMAIN + 100
    dom_start = np.array([0, 1, 2, 1000], np.int64)
    _, dom_blk = domain_blocks(dom_start)
    blk_bounds, el_bounds = domain_tasks(dom_start, dom_start[1:].copy(), dom_blk, n, 3)
    assert el_bounds.tolist() == [0, 2 * DOMAIN, n, n]
    assert blk_bounds[2] == blk_bounds[3] == dom_blk[-1]
    assert [task_domains(el_bounds, t) for t in range(3)] == [(0, 2), (2, 3), (0, 0)]


def test_each_task_runs_the_rows_of_its_own_elements() -> None:
    """The rows of a task's blocks have their first element among the task's elements: the
    force rows it writes are the ones its gather reads, but for contacts across a cut."""
    sim = _packing(40, 2)
    p = sim.pairs
    blk_start, dom_blk = p.blocks
    blk_bounds, el_bounds = domain_tasks(p.dom_start, p.dom_split, dom_blk, len(sim.x), 2)
    assert 0 < el_bounds[1] < len(sim.x)
    for t in range(2):
        rows = slice(blk_start[blk_bounds[t]], blk_start[blk_bounds[t + 1]])
        assert np.all((p.a[rows] >= el_bounds[t]) & (p.a[rows] < el_bounds[t + 1]))
    cut = el_bounds[1]
    across = np.count_nonzero((p.a < cut) & (p.b >= cut))
    assert 0 < across < 0.1 * len(p.a)


def test_the_results_do_not_depend_on_the_tasks() -> None:
    """One task (serial), and the threaded step cut into 2, 3 and 7 tasks: the same bits, the
    walls' loads included, in a scene with walls, one of them moving, gravity and loads."""
    runs = []
    for n_tasks in (0, 2, 3, 7):
        sim = _packing(40, 3, parallel=n_tasks > 0, walls=True)
        if n_tasks:
            sim.work = rows_array(n_tasks, ROW_WORK, zero=False)  # a scratch row per task
            sim._tasks = lambda s=sim, k=n_tasks: domain_tasks(  # type: ignore[method-assign]
                s.pairs.dom_start, s.pairs.dom_split, s.pairs.blocks[1], len(s.x), k
            )
        assert sim.advance(120) == 0
        runs.append(
            (sim.x.copy(), sim.v.copy(), sim.omega.copy(), sim.energy.copy(), sim.walls.load.copy())
        )
        assert sim.rebuilds > 1 and np.all(sim.walls.load > 0.0)
    for other in runs[1:]:
        for p, q in zip(runs[0], other, strict=True):
            assert np.array_equal(p, q)
