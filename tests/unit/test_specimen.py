"""cem_core.specimen: the specimen document the web page draws (and cem plot's geometry)."""

from __future__ import annotations

import json
import math

import numpy as np

from cem_core.specimen import crack_segments, scene_box, specimen, wall_segment, walls_of


def _two_discs_on_a_floor() -> tuple[np.ndarray, np.ndarray, list[dict]]:
    x = np.array([[0.0, 1.0], [2.0, 1.0]])
    r = np.array([1.0, 1.0])
    walls = walls_of(
        ["floor", "post"],
        a=np.array([[0.0, 0.0], [5.0, 0.0]]),
        tangent=np.array([[1.0, 0.0], [0.0, 1.0]]),
        length=np.array([math.inf, 3.0]),
        active=np.array([True, False]),
    )
    return x, r, walls


def test_walls_reach_past_the_box_and_segments_keep_their_ends() -> None:
    x, r, walls = _two_discs_on_a_floor()
    box = scene_box(x, r, walls)
    # the box holds the discs and the segment wall (x = 5), but not the inactive line's span
    assert box[0, 0] < -1.0 and box[1, 0] > 5.0 and box[1, 1] > 3.0
    p0, p1 = wall_segment(walls[0], box)
    assert p0[0] < box[0, 0] and p1[0] > box[1, 0] and p0[1] == p1[1] == 0.0
    q0, q1 = wall_segment(walls[1], box)
    np.testing.assert_allclose([q0, q1], [[5.0, 0.0], [5.0, 3.0]])


def test_a_crack_is_drawn_across_a_near_pair_only() -> None:
    x = np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 0.0]])
    r = np.ones(3)
    segs = crack_segments(x, r, np.array([[0, 1], [1, 2]]))
    assert segs.shape == (1, 2, 2)  # (1, 2) are 8 cm apart: no place to draw it
    np.testing.assert_allclose(segs[0], [[1.0, -0.5], [1.0, 0.5]])


def test_the_document_is_json_with_every_disc_and_the_broken_count() -> None:
    x, r, walls = _two_discs_on_a_floor()
    doc = json.loads(json.dumps(specimen(12, 0.25, x, r, walls, np.array([[0, 1]]))))
    assert doc["step"] == 12 and doc["time"] == 0.25
    assert doc["discs"] == {"x": [0.0, 2.0], "y": [1.0, 1.0], "r": [1.0, 1.0]}
    assert [w["active"] for w in doc["walls"]] == [True, False]
    assert doc["broken"] == 1 and len(doc["cracks"]) == 1
    assert doc["units"]["length"] == "cm"
