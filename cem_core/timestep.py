"""The time step of a case before it runs: the approach speed, critical_dt, the chosen dt,
and the cost estimate for quotas (docs/STABILITY.md)."""

from __future__ import annotations

import math

import numpy as np

from cem_core import preparation
from cem_core.case import Case, FromFile
from cem_core.contact.layout import N_FC, N_HIST, N_RES, N_SPILL
from cem_core.errors import (
    CaseError,
)
from cem_core.generators import element_count
from cem_core.io.paths import NETWORK_COLUMNS
from cem_core.prepared import read_specimen
from cem_core.scene import Scene, build_scene, param_tables
from cem_core.stability import (
    impact_overlap_ratio,
    initial_limit,
    static_limit,
)


def impact_speed(case: Case, scene: Scene) -> float:
    """Approach speed [cm/s] behind critical_dt: the guard's value, else the fastest motion."""
    if case.guards.impact_speed is not None:
        return case.guards.impact_speed
    speeds = [1.0, float(np.hypot(*scene.v.T).max()) if len(scene.v) else 0.0]
    speeds += [float(np.hypot(*w.velocity)) for w in case.walls]
    speeds += [
        float(np.hypot(*w.velocity))
        for st in case.stages
        for w in st.walls.values()
        if w.velocity is not None
    ]
    if case.preparation is not None:
        box = preparation.box_of(case, scene.walls, scene.x, scene.radius)
        speeds += [
            float(np.hypot(*v)) for v in preparation.wall_speeds(case, scene.walls, box).values()
        ]
    return max(speeds)


def critical_dt(case: Case, scene: Scene | None = None) -> float:
    """The stable-step estimate [s] of a case before it runs (docs/MODEL.md"""
    scene = scene or build_scene(case)
    start = initial_limit(
        scene.x, scene.radius, scene.mass, scene.species, scene.pp, scene.pw, scene.walls
    )
    return min(
        start,
        static_limit(
            scene.radius,
            scene.mass,
            scene.species,
            scene.pp,
            scene.pw,
            len(scene.walls),
            impact_speed(case, scene),
        ),
    )


def choose_dt(case: Case, scene: Scene) -> tuple[float, float]:
    """(dt, critical_dt); raises CaseError when a fixed dt is above the limit."""
    v = impact_speed(case, scene)
    ratio, where = impact_overlap_ratio(
        scene.radius, scene.mass, scene.species, scene.pp, scene.pw, len(scene.walls), v
    )
    if ratio > 0.5:
        raise CaseError(
            [
                {
                    "field": "contacts",
                    "message": f"an impact at {v:.4g} cm/s ({where}) would overlap "
                    f"{ratio:.3g} radii (docs/MODEL.md, but the law holds for overlaps "
                    "below half a radius: raise kn or lower the speeds (guards.impact_speed)",
                }
            ]
        )
    crit = critical_dt(case, scene)
    if case.dt == "auto":
        return case.dt_safety * crit, crit
    if case.dt > crit and not case.allow_unstable:
        raise CaseError(
            [
                {
                    "field": "dt",
                    "message": f"{case.dt:.4g} s is above the stable limit "
                    f"critical_dt = {crit:.4g} s "
                    f"(margin {crit / case.dt:.3g}); use dt <= {crit:.4g}, dt: 'auto', "
                    "or allow_unstable: true",
                }
            ]
        )
    return float(case.dt), crit


# The price list of estimate_cost, in exact element-steps (the CPU of one element-step of a
# settled bonded heap with exact integration), as benchmarks/cost_model.py measures them
# (benchmarks/RESULTS.md, cost model), rounded up above the largest of its runs. A sampled
# element-step is priced at three contact rows (a planar contact graph), the heap has two.
PRICE_STEP = 5.0  # the step's own work (one disc and one wall measured)
PRICE_SAMPLED_BASE = 5.0  # a sampled element-step before its points
PRICE_SAMPLED_POINT = 0.25  # one integration point of an element-step
PRICE_WALL_STEP = 0.02  # one wall in a step
PRICE_WALL_CHECK = 0.02  # one element-wall candidate check, priced at every step
PRICE_WALL_RUN = 60_000.0  # one wall's series in the file (created once per run)
PRICE_SAMPLE = 3_000.0  # one sample: the chunk, energy, contacts, the XDMF frame
PRICE_WALL_SAMPLE = 250.0  # one wall in a sample
PRICE_ELEMENT_SAMPLE = 30.0  # one element in a sample (its frame)
PRICE_ELEMENT_CHECK = 1.5  # one element in a stability check
# bytes written, uncompressed: a frame's 6 float64 per element; per sample and series its
# step and time; per wall position, force and active; energy 11 terms, contacts 3 counts,
# P-H 3 values; the XDMF sidecar measured at 2.7 kB per frame, index digits included. Once
# per run: the case's JSON and the file's structure (measured 145 kB for the rebound
# example, 18 kB more per wall, whose series are groups of their own)
RUN_BYTES = 160 * 1024
WALL_RUN_BYTES = 20 * 1024
FRAME_BYTES_PER_ELEMENT = 6 * 8
SERIES_BYTES = 16
WALL_SAMPLE_BYTES = 5 * 8 + SERIES_BYTES
SAMPLE_BYTES = (11 + 3 + 3) * 8 + 3 * SERIES_BYTES
XDMF_FRAME_BYTES = 3_072
# the contact network (output.contact_network): a row per contact, at most 3 (n + walls) of
# them (a planar contact graph whose nodes are the elements and the walls), its span and
# step and time per sample, and its XDMF grid, measured at 4.1 kB per sample (5 kB with the
# index digits of a long run)
NETWORK_ROW_BYTES = sum(
    np.dtype(dtype).itemsize * math.prod(shape) for dtype, shape, _ in NETWORK_COLUMNS.values()
)
NETWORK_SAMPLE_BYTES = 2 * 8 + SERIES_BYTES + 5_120
# the restart state written as the file closes (cem_core.restart): per element its
# kinematics, x_ref, order and constraint bits; per contact row its history, spill, result
# and force rows and its two keys, for at most 4 (n + walls) rows (the candidates within
# the skin); and the headers of its 40 datasets
CHECKPOINT_ELEMENT_BYTES = 10 * 8
CHECKPOINT_ROW_BYTES = (N_HIST + N_SPILL + N_RES + N_FC + 2) * 8
CHECKPOINT_BYTES = 40 * 1024


def estimate_cost(case: Case) -> dict[str, int]:
    """elements, walls, steps, samples, the work (``element_steps``, in exact element-steps)
    and output bytes of a case, for quotas; raises CaseError.

    Nothing is generated or compiled: the element count comes from the list or the
    generator's own size, and dt: auto is priced with the impact limit of the size classes
    (the overlaps present at the start, which can only lower dt further, are not built).
    The work prices what the kernels do (the constants above): sampled integration per
    point, every wall in every step, sample and stability check, and each wall's series.
    """
    try:
        n = element_count(case)
        dt = case.dt_safety * _class_limit(case) if case.dt == "auto" else float(case.dt)
    except (ValueError, ArithmeticError) as exc:
        if isinstance(exc, CaseError):
            raise
        raise CaseError([{"field": "case", "message": f"cannot price the case: {exc}"}]) from None
    if not dt > 0.0 or not math.isfinite(case.duration / dt):
        raise CaseError([{"field": "dt", "message": f"the time step would be {dt:.4g} s"}])
    steps = math.ceil(case.duration / dt)
    walls = len(case.walls)
    out = case.output
    samples = steps // out.every + 1
    checks = steps // max(out.every, case.guards.check_every) + 1
    element = (
        1.0
        if case.integration == "exact"
        else PRICE_SAMPLED_BASE + PRICE_SAMPLED_POINT * case.integration_points
    )
    per_step = PRICE_STEP + n * element + walls * (PRICE_WALL_STEP + n * PRICE_WALL_CHECK)
    per_sample = PRICE_SAMPLE + walls * PRICE_WALL_SAMPLE + n * PRICE_ELEMENT_SAMPLE
    work = (
        steps * per_step
        + samples * per_sample
        + checks * n * PRICE_ELEMENT_CHECK
        + walls * PRICE_WALL_RUN
    )
    frame = n * FRAME_BYTES_PER_ELEMENT + SERIES_BYTES + XDMF_FRAME_BYTES if out.frames else 0
    if out.contact_network:
        frame += 3 * (n + walls) * NETWORK_ROW_BYTES + NETWORK_SAMPLE_BYTES
    checkpoint = (
        CHECKPOINT_BYTES + n * CHECKPOINT_ELEMENT_BYTES + 4 * (n + walls) * CHECKPOINT_ROW_BYTES
    )
    output_bytes = (
        RUN_BYTES
        + checkpoint
        + len(case.model_dump_json())
        + walls * WALL_RUN_BYTES
        + samples * (frame + walls * WALL_SAMPLE_BYTES + SAMPLE_BYTES)
    )
    return {
        "elements": n,
        "walls": walls,
        "steps": steps,
        "samples": samples,
        "element_steps": math.ceil(work),
        "output_bytes": int(output_bytes),
    }


def _class_limit(case: Case) -> float:
    """critical_dt [s] of the case's size classes at its approach speed, without a scene."""
    from cem_core.generators import size_classes

    radius, species = size_classes(case)
    materials = list(case.materials)
    density = np.array([case.materials[m].density for m in materials])[species]
    pp, pw = param_tables(case, materials)
    speeds = [1.0] + [float(np.hypot(*w.velocity)) for w in case.walls]
    if isinstance(case.elements, list):
        speeds += [float(np.hypot(e.vx, e.vy)) for e in case.elements]
    if isinstance(case.elements, FromFile):
        speeds += [float(np.hypot(*read_specimen(case.elements).v.T).max(initial=0.0))]
    v = case.guards.impact_speed or max(speeds)
    return static_limit(radius, density * math.pi * radius**2, species, pp, pw, len(case.walls), v)
