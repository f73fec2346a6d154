"""Checks of a scene that need the engine (the neighbour search): run before a run starts."""

from __future__ import annotations

import numpy as np

from cem_core.dynamics.neighbours import touching_pairs
from cem_core.errors import CaseError
from cem_core.scene import Scene


def check_overlaps(scene: Scene) -> None:
    """CaseError naming the element when two elements start deep inside each other
    (coincident centres, or an overlap above half the smaller radius): the law assumes small
    overlaps (docs/MODEL.md)."""
    x, r = scene.x, scene.radius
    pi, pj = touching_pairs(x, r)
    if not len(pi):
        return
    d = np.hypot(*(x[pj] - x[pi]).T)
    deep = (r[pi] + r[pj] - d) > 0.5 * np.minimum(r[pi], r[pj])
    if deep.any():
        k = int(np.argmax(deep))
        i, j = int(pi[k]), int(pj[k])
        what = (
            "coincident centres"
            if d[k] == 0.0
            else f"overlap {r[i] + r[j] - d[k]:.4g} cm > half the smaller radius"
        )
        raise CaseError(
            [
                {
                    "field": f"elements[{j}]",
                    "message": f"starts deep inside element {i}: {what}; move it apart to an "
                    f"overlap below {0.5 * min(r[i], r[j]):.4g} cm",
                }
            ]
        )
