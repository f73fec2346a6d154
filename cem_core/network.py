"""The contact network now (output.contact_network), read from the contact tables' rows.

Every row's result (res) is what the contact law wrote for it at the last step, so the
network of a sample costs the host a pass over the tables at that sample only: the step
computes nothing for it. A contact is in the network while it touches (b > 0) or when its
last points failed in tension at the last step; these are the rows the contact tallies
count (cem_core.dynamics.scatter).
"""

from __future__ import annotations

import numpy as np

from cem_core.contact.layout import C_FX, C_FY, R_B, R_FN, R_FS, R_M, R_WBREAK, R_WSLIP, R_WT
from cem_core.dynamics.system import Simulation
from cem_core.dynamics.tables import ContactTable
from cem_core.io import paths

__all__ = ["contact_network"]

_BONDED, _SLIPPING, _BROKEN = (
    paths.NETWORK_STATES.index(s) for s in ("bonded", "slipping", "broken")
)


def _touching(table: ContactTable) -> np.ndarray:
    res = table.res
    return np.flatnonzero((res[:, R_B] > 0.0) | (res[:, R_WBREAK] > 0.0))


def _state(res: np.ndarray) -> np.ndarray:
    """paths.NETWORK_STATES of result rows ``res``; the later state wins."""
    state = np.zeros(len(res), np.int8)
    state[res[:, R_WT] > 0.0] = _BONDED
    state[res[:, R_WSLIP] > 0.0] = _SLIPPING
    state[res[:, R_WBREAK] > 0.0] = _BROKEN
    return state


def _columns(table: ContactTable, k: np.ndarray) -> dict[str, np.ndarray]:
    res = table.res[k]
    return {
        "normal_force": res[:, R_FN],
        "shear_force": res[:, R_FS],
        "moment": res[:, R_M],
        "force": table.fc[k][:, [C_FX, C_FY]],
        "width": res[:, R_B],
        "bonded_width": res[:, R_WT],
        "state": _state(res),
    }


def contact_network(sim: Simulation, order: np.ndarray) -> dict[str, np.ndarray]:
    """The contacts of ``sim`` as the columns of paths.NETWORK_COLUMNS: pair rows first,
    then wall rows, elements in the case's numbering (the simulation's element k is the
    case's ``order[k]``)."""
    x = sim.x
    p = _touching(sim.pairs)
    pi, pj = sim.pairs.a[p], sim.pairs.b[p]
    pairs = {
        "i": order[pi],
        "j": order[pj],
        "ends": np.stack((x[pi], x[pj]), axis=1),
        **_columns(sim.pairs, p),
    }
    w = _touching(sim.wall_rows)
    ei, wi = sim.wall_rows.a[w], sim.wall_rows.b[w]
    walls = sim.walls
    normal = walls.normal[wi]
    gap = np.einsum("kd,kd->k", x[ei] - walls.a[wi], normal)
    foot = x[ei] - gap[:, None] * normal  # the centre's projection on the wall's line
    on_walls = {
        "i": order[ei],
        "j": -1 - wi,
        "ends": np.stack((x[ei], foot), axis=1),
        **_columns(sim.wall_rows, w),
    }
    return {c: np.concatenate((pairs[c], on_walls[c])) for c in paths.NETWORK_COLUMNS}
