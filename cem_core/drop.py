"""Sequential gravitational deposition: each disc is dropped and rolls until it rests.

A disc of a random size is let fall at a random x. It lands on the base or on the disc it
meets first, and rolls down over that disc (rigid discs, no bounce) until it touches a
second one, the base or a side. It rests when its centre lies between its two supports;
otherwise it rolls on over the lower one. Each disc thus rests on the ones laid before it in
a pocket that gravity alone keeps it in, without overlap: a dense random packing (area
fraction about 0.74 for four sizes in a slope) that a stage only has to compress by the
self-weight, nothing falls (Visscher and Bolsterli's construction, here polydisperse).
A disc that comes to rest outside the region is discarded; the packing is full once
``MISSES`` drops in a row are discarded.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cem_core.case import Element, SizeClass

GAP = 1.0e-4
"""Every disc is laid as if GAP x the largest diameter larger [-]: neighbours start that far
apart, so the first contact step approaches at the settling speed instead of starting at
delta = 0 at rest, where the dashpot of the vanishing width (eta ~ b^(-1/2)) is unbounded."""

MISSES = 200
"""Consecutive discarded drops that end the packing."""

_MAX_ROLLS = 200  # supports one disc may roll over before its drop is discarded


class _Pile:
    """The discs laid so far: centres (cm) and contact radii (radius + half the gap, cm)."""

    def __init__(self, x_left: float, x_right: float, y0: float) -> None:
        self.x_left, self.x_right, self.y0 = x_left, x_right, y0
        self.xy = np.zeros((0, 2))
        self.r = np.zeros(0)

    def add(self, x: float, y: float, r: float) -> None:
        self.xy = np.vstack([self.xy, [x, y]])
        self.r = np.append(self.r, r)

    def fall(self, x: float, y: float, r: float, off: int = -1) -> tuple[float, int | None]:
        """Height where a disc falling at x from height y lands, and the disc it lands on
        (None: the base); ``off`` is the disc it has just rolled off."""
        s = self.r + r
        dx = x - self.xy[:, 0]
        hit = np.abs(dx) < s
        land = np.full(len(s), -np.inf)
        land[hit] = self.xy[hit, 1] + np.sqrt(s[hit] ** 2 - dx[hit] ** 2)
        land[land > y + 1e-9] = -np.inf  # discs above the start are not in the way
        if off >= 0:
            land[off] = -np.inf
        j = int(np.argmax(land)) if len(land) else -1
        if j < 0 or land[j] <= self.y0 + r:
            return self.y0 + r, None
        return float(land[j]), j

    def roll(self, x: float, y: float, r: float, j: int) -> tuple[float, float, int | str | None]:
        """Roll a disc at (x, y) on disc j downhill to its next contact: (x, y, what it
        touches: a disc, "rest" on the base or a side, None: it rolls off j)."""
        cj, sj = self.xy[j], self.r[j] + r
        side = 1.0 if x >= cj[0] else -1.0
        a0 = math.atan2(x - cj[0], y - cj[1])  # angle from the vertical over j
        a_off = 0.5 * math.pi - side * a0  # turning left until level with j's centre
        best: tuple[float, float, float, int | str] | None = None

        def offer(px: float, py: float, what: int | str) -> None:
            nonlocal best
            turn = (math.atan2(px - cj[0], py - cj[1]) - a0) * side
            if 1e-12 < turn <= a_off and (best is None or turn < best[0]):
                best = (turn, px, py, what)

        d = np.hypot(*(self.xy - cj).T)
        sk = self.r + r
        near = (d < sj + sk) & (d > np.abs(sj - sk))
        near[j] = False
        for k in np.flatnonzero(near):
            ex = (self.xy[k] - cj) / d[k]
            along = (sj**2 - sk[k] ** 2 + d[k] ** 2) / (2.0 * d[k])
            h = math.sqrt(max(sj**2 - along**2, 0.0))
            for sg in (1.0, -1.0):
                p = cj + along * ex + sg * h * np.array([-ex[1], ex[0]])
                offer(float(p[0]), float(p[1]), int(k))
        dy = self.y0 + r - cj[1]
        if abs(dy) <= sj:
            offer(cj[0] + side * math.sqrt(sj**2 - dy**2), self.y0 + r, "rest")
        wall = self.x_right - r if side > 0 else self.x_left + r
        dx = wall - cj[0]
        if abs(dx) <= sj:
            offer(wall, cj[1] + math.sqrt(sj**2 - dx**2), "rest")
        if best is None:
            return cj[0] + side * sj, float(cj[1]), None
        return best[1], best[2], best[3]

    def settle(self, x: float, r: float, y_top: float) -> tuple[float, float] | None:
        """Where a disc dropped at x comes to rest (None: it found no rest)."""
        y, on = self.fall(x, y_top + 2.0 * r, r)
        for _ in range(_MAX_ROLLS):
            if on is None:
                return x, y
            x, y, what = self.roll(x, y, r, on)
            if what is None:  # rolled off the side of its support: falls again
                y, on = self.fall(x, y, r, on)
            elif what == "rest":
                return x, y
            else:
                assert isinstance(what, int)
                lo, hi = sorted((float(self.xy[on, 0]), float(self.xy[what, 0])))
                if lo <= x <= hi:
                    return x, y
                on = what  # the second support is on the downhill side: roll over it
        return None


def drop(
    x_left: float,
    x_right: Callable[[float], float],
    y0: float,
    y_top: float,
    sizes: list[SizeClass],
    rng: np.random.Generator,
) -> list[Element]:
    """Discs dropped into the region x_left <= x <= x_right(y), y0 <= y <= y_top [cm], from
    a side wall at x_left to one at x_right(y0), each kept if it rests inside the region."""
    frac = np.array([s.fraction for s in sizes], dtype=float)
    grow = 0.5 * GAP * max(s.diameter for s in sizes)
    pile = _Pile(x_left, x_right(y0), y0)
    out: list[Element] = []
    misses = 0
    while misses < MISSES:
        sc = sizes[int(rng.choice(len(sizes), p=frac / frac.sum()))]
        r = 0.5 * sc.diameter + grow
        if pile.x_right - pile.x_left < 2.0 * r:
            break
        rest = pile.settle(float(rng.uniform(x_left + r, pile.x_right - r)), r, y_top)
        if rest is None or rest[1] + r > y_top or rest[0] + r > x_right(rest[1]):
            misses += 1
            continue
        misses = 0
        pile.add(rest[0], rest[1], r)
        out.append(Element(x=rest[0], y=rest[1], r=r - grow, material=sc.material))
    return out
