"""Contact parameter tables for the tests that build a Simulation directly: each row by the
constants' names (:func:`cem_core.contact.layout.pack_params`), never by column position, so
a new column of the layout changes none of them."""

from __future__ import annotations

import numpy as np

from cem_core.contact.layout import pack_params


def param_table(**constants: float) -> np.ndarray:
    """The (1, 1, N_PARAMS) table of one class of contacts (one species, or one wall) from
    its constants kn, ks [dyn/cm^3], zeta_n, zeta_s, mu [-] and cohesion [dyn/cm^2]."""
    return pack_params(constants).reshape(1, 1, -1)
