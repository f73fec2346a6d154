"""The paper's experiments as cases (Hisatake, Murakami & Mori, sec. 3; docs/MODEL.md

Every example is a plain case dict, printed by ``cem example NAME`` and run by
``cem run NAME -o OUT.h5``. Where the paper is silent, the choice is written next to it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

# Table 1 (uniaxial compression), element-element; mu = "u" 0.0 (A17)
TABLE1 = {"kn": 1.0e7, "ks": 0.25e7, "zeta_n": 1.0, "zeta_s": 1.0, "mu": 0.0, "cohesion": 1.0e5}
# Table 2 (slope); element-element c = 1e8 as printed (suspicious, A16)
TABLE2_EE = {"kn": 1.0e7, "ks": 0.25e7, "zeta_n": 1.0, "zeta_s": 1.0, "mu": 0.89, "cohesion": 1.0e8}
TABLE2_EW = {"kn": 2.0e7, "ks": 0.5e7, "zeta_n": 1.0, "zeta_s": 1.0, "mu": 0.89, "cohesion": 1.0e5}
GRAVITY = (0.0, -980.0)


def rebound() -> dict[str, Any]:
    """Fig. 6-7: a d = 0.16 cm disc thrown at a wall at 1 cm/s; wall c = mu = g = 0 (A21).

    The disc starts v dt / 2 from the wall, so the first contact step has delta = v dt / 2.
    """
    dt = 2.5e-5
    return {
        "name": "rebound",
        "dt": dt,
        "duration": 0.004,
        "elements": [{"x": 0.0, "y": 0.08 + 0.5 * dt, "r": 0.08, "vy": -1.0}],
        "walls": [{"name": "wall", "point": [0.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": TABLE1,
            "element_wall": {
                "kn": 2.0e7,
                "ks": 0.5e7,
                "zeta_n": 1.0,
                "zeta_s": 1.0,
                "mu": 0.0,
                "cohesion": 0.0,
            },
        },
        "output": {"every": 4},
    }


def _bar(ramp: float) -> dict[str, Any]:
    """Fig. 5: five bonded d = 0.16 cm elements, both ends pinned, a load on the middle one.

    The paper gives no constants or load (A23): Table 1 constants, initial overlap 0.005 cm
    (bond width 0.04 cm, docs/MODEL.md, g = 0, P = 150 dyn downward on element 2.
    Bending failure of the mid bonds starts near 110 dyn (K_theta = k_n b^3/12): both loads
    bend the bar and open its bonds at the tensile edges; the sudden one, which overshoots,
    breaks about twice as many points.
    """
    return {
        "name": "bar",
        "dt": 2.5e-5,
        "duration": 0.06,
        "elements": {"generator": "chain", "n": 5, "radius": 0.08, "overlap": 0.005},
        "contacts": {"element_element": TABLE1},
        "constraints": [{"elements": [0, 4], "fix": ["x", "y"]}],
        "loads": [{"element": 2, "force": [0.0, -150.0], "start": 0.01, "ramp": ramp}],
        "output": {"every": 20},
    }


def bar_slow() -> dict[str, Any]:
    return {**_bar(0.04), "name": "bar-slow"}


def bar_sudden() -> dict[str, Any]:
    return {**_bar(0.0), "name": "bar-sudden"}


def uniaxial(kind: int, count: int = 200, seed: int = 7, aspect: float = 2.0) -> dict[str, Any]:
    """Sec. 3.2 / Fig. 8-9: a bonded self-standing specimen of Type ``kind`` (1, 2 or 3)
    of ``count`` discs, ``aspect`` times as tall as wide, compressed at 1 cm/s to failure.

    Preparation is not in the paper (A24; docs/MODEL.md, "Specimen preparation"): discs
    placed at random in a loose box (area fraction 0.42) are compacted isotropically without
    cohesion, friction or gravity to an area fraction of 0.84, then left to come to rest
    under gravity in the box; the bonds form there (the bonding instant). The side walls and
    the lid are removed and the specimen stands alone until it is at rest
    ("self-standing"); at the Type 3 instant the platen is placed on top and moved down
    at 1 cm/s until P has fallen to 0.8 of its peak ("compress"). Wall constants: Table 2's
    wall column with c = 0 (no bonding to the platens), mu = 0.89 (A18).

    Not the paper's (docs/AMBIGUITIES.md C16-C18): ``rotation_anchor`` with its ``roll``
    bound and ``damping_refit``. Past the peak, discs slide around each other (mu = 0,
    Table 1) and the literal theta = -(phi - phi0) took the overlap out of the springs until
    the overlap guard stopped every run (C16); discs that roll on each other like gears
    stopped runs on the rotation guard (C17), and pairs rolling apart on the overlap guard
    through their dashpots (C18).
    """
    cohesion = 0.5e5 if kind == 2 else 1.0e5
    policy = "frozen-initial" if kind == 3 else "history"
    area = count * sum(math.pi * (0.5 * d) ** 2 for d in (0.30, 0.16)) / 2.0
    width = math.sqrt(area / 0.84 / aspect)
    loose = math.sqrt(0.84 / 0.42)
    w0, h0 = round(loose * width, 3), round(loose * aspect * width, 3)  # as a user writes it
    # A specimen taller than the 200-disc one of aspect 2 (``grow``: the heights' ratio) gets
    # a longer travel cap (the travel to the peak is a strain) and compaction walls of the
    # same speed, about 13 cm/s at the lid (the impact speed that sets the stable dt,
    # docs/STABILITY.md). The dashpots damp its slowest oscillation at a rate ~ 1/height^2,
    # so the time it may take to come to rest grows so.
    grow = max(1.0, math.sqrt(count / 200.0 * aspect / 2.0))
    travel = round(grow, 2)
    rest, standing = round(grow**2, 2), round(0.3 * grow**2, 2)  # the most each may take [s]
    compact = 0.3 * grow  # the box shrinks 29 % at strain_rate 2 / grow [s]
    removed = {"left": {"active": False}, "right": {"active": False}}
    return {
        "name": f"uniaxial-type{kind}",
        "dt": 2.5e-5,
        "duration": round(compact + rest + standing + travel, 2),
        "gravity": list(GRAVITY),
        "region_policy": policy,
        "rotation_anchor": {"bound": 0.01, "roll": 1.0},
        "damping_refit": True,
        "elements": {
            "generator": "random",
            "box": [0.0, 0.0, w0, h0],
            "count": count,
            "seed": seed,
            "sizes": [{"diameter": 0.30, "fraction": 0.5}, {"diameter": 0.16, "fraction": 0.5}],
        },
        "walls": [
            {"name": "base", "point": [0.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "left", "point": [0.0, 0.0], "normal": [1.0, 0.0]},
            {"name": "right", "point": [w0, 0.0], "normal": [-1.0, 0.0]},
            {"name": "top", "point": [0.0, h0], "normal": [0.0, -1.0]},
        ],
        "contacts": {
            "element_element": {**TABLE1, "cohesion": cohesion},
            "element_wall": {**TABLE2_EW, "cohesion": 0.0},
        },
        "preparation": {
            "area_fraction": 0.84,
            "strain_rate": round(2.0 / grow, 3),
            "rest": 1e-4,
            "rest_for": 0.05,
            "duration": rest,
        },
        "stages": [
            {
                "name": "self-standing",
                "duration": standing,
                "walls": {**removed, "top": {"active": False}},
                "stop": {"kinetic_ratio": 1e-4},
            },
            {
                "name": "compress",
                "freeze_bonds": True,
                "walls": {**removed, "top": {"touch": True, "velocity": [0.0, -1.0]}},
                "stop": {"wall_travel": ["top", travel], "load_drop": 0.8, "load_drop_after": 0.02},
            },
        ],
        "ph": {"wall": "top", "base": "base"},
        "output": {"every": 80},
    }


def uniaxial_type1() -> dict[str, Any]:
    """Type 1: c = 1.00e5 dyn/cm^2, region history (tension where contact existed)."""
    return uniaxial(1)


def uniaxial_type2() -> dict[str, Any]:
    """Type 2: c = 0.50e5 dyn/cm^2 (half of Type 1); the paper: P smaller than Type 1."""
    return uniaxial(2)


def uniaxial_type3() -> dict[str, Any]:
    """Type 3: c = 1.00e5, tension only within the pre-compression region III ∩ C0 (A22)."""
    return uniaxial(3)


def slope() -> dict[str, Any]:
    """Sec. 3.3 / Fig. 10: a ~60 degree slope of four sizes, a plate pushed onto the shoulder.

    Not in the paper (A24, its packing is unknown; AMBIGUITIES C19): the discs are dropped
    one by one into pockets of the ones before (``packing: drop``), so the slope starts dense
    and at rest. It is compressed by its own weight with cohesion off and rotations locked
    ("settle", 0.1 s), bonded there ("rest", 0.2 s, the bonding instant: bonds at the
    self-weight overlaps), and the plate, 6 cm inward from the crest, moves down at 2 cm/s
    until P has fallen to 0.8 of its peak, or for 2 cm. c (element-element) = 1e8 as printed
    (A16): the slope stays bonded until loaded and the plate punches into it.
    ``--set contacts.element_element.cohesion=1e4``: a wedge under the plate and the face
    slips along a line about 43 degrees from horizontal (docs/MODEL.md section 6,
    tests/validation/test_slope.py).
    """
    height, base, plate = 12.0, 24.0, 6.0  # [cm]
    crest = base - height / math.tan(math.radians(60.0))
    return {
        "name": "slope",
        "dt": 4.0e-5,
        "duration": 1.3,
        "gravity": list(GRAVITY),
        "elements": {
            "generator": "slope",
            "x0": 0.0,
            "x1": base,
            "height": height,
            "angle_deg": 60.0,
            "seed": 3,
            "packing": "drop",
            "sizes": [{"diameter": d, "fraction": 0.25} for d in (0.75, 0.96, 1.17, 1.39)],
        },
        "walls": [
            {"name": "base", "point": [-5.0, 0.0], "normal": [0.0, 1.0]},
            {"name": "left", "point": [0.0, 0.0], "normal": [1.0, 0.0]},
            {"name": "plate", "point": [crest, height + 2.0], "end": [crest - plate, height + 2.0]},
        ],
        "contacts": {"element_element": TABLE2_EE, "element_wall": TABLE2_EW},
        "stages": [
            {"name": "settle", "duration": 0.1, "lock_rotation": True, "cohesion": False},
            {"name": "rest", "duration": 0.2, "bond": True},
            {
                "name": "load",
                "walls": {"plate": {"touch": True, "velocity": [0.0, -2.0]}},
                "stop": {"wall_travel": ["plate", 2.0], "load_drop": 0.8, "load_drop_after": 0.2},
            },
        ],
        "ph": {"wall": "plate", "base": "base"},
        "output": {"every": 100},
    }


def tape_ball() -> dict[str, Any]:
    """Sec. 1.1: a ball rolled on adhesive tape slows and stops (docs/MODEL.md

    d = 0.16 cm resting at its static overlap, rolling at 1 cm/s; wall c = 1e5 (the tape),
    zeta = 0; ``--set contacts.element_wall.cohesion=0`` is the control.
    """
    r, delta_s = 0.08, 2.7732e-4
    return {
        "name": "tape-ball",
        "dt": 1.0e-6,
        "duration": 0.02,
        "gravity": list(GRAVITY),
        "elements": [{"x": 0.0, "y": r - delta_s, "r": r, "vx": 1.0, "omega": -1.0 / r}],
        "walls": [{"name": "tape", "point": [-10.0, 0.0], "normal": [0.0, 1.0]}],
        "contacts": {
            "element_element": TABLE1,
            "element_wall": {
                "kn": 2.0e7,
                "ks": 0.5e7,
                "zeta_n": 0.0,
                "zeta_s": 0.0,
                "mu": 0.89,
                "cohesion": 1.0e5,
            },
        },
        "output": {"every": 100},
    }


_EXAMPLES: dict[str, Callable[[], dict[str, Any]]] = {
    "rebound": rebound,
    "bar-slow": bar_slow,
    "bar-sudden": bar_sudden,
    "uniaxial-type1": uniaxial_type1,
    "uniaxial-type2": uniaxial_type2,
    "uniaxial-type3": uniaxial_type3,
    "slope": slope,
    "tape-ball": tape_ball,
}


def list_examples() -> list[str]:
    return sorted(_EXAMPLES)


def example_title(name: str) -> str:
    """The first line of the example's description (its function's docstring)."""
    return (_EXAMPLES[name].__doc__ or name).strip().splitlines()[0]


def example_case(name: str) -> dict[str, Any]:
    """A fresh copy of the example case ``name``."""
    if name not in _EXAMPLES:
        raise KeyError(f"unknown example {name!r}; known: {', '.join(list_examples())}")
    return copy.deepcopy(_EXAMPLES[name]())
