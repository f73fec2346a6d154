"""A run's energy balance (docs/ENERGY.md): what the energies now, the booked terms and the
external work leave unexplained since an origin, against the energy that entered."""

from __future__ import annotations

from cem_core.dynamics import books
from cem_core.dynamics.books import E_DISS, E_ELASTIC, E_GRAV, E_KIN, E_ROT, E_WORK, ENERGY_AT
from cem_core.dynamics.system import Simulation

BOOKED = {c.name: ENERGY_AT[c.name] for c in books.BOOKED}
"""The booked energy terms' columns of ``Simulation.energy``, by name (declared, with their
meanings and units, in :data:`cem_core.dynamics.books.BOOKED`). Their sum is ``dissipated``."""


class EnergyBalance:
    """error = (E_kin + E_rot + E_grav + E_el + E_diss - W) now, less the same at the origin
    (the first call) [erg/cm]; scale = the energy that entered since (:meth:`energy_in`) plus the
    booked terms' sizes [erg/cm]."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.e0: float | None = None  # the origin's total; None until the first call
        self.pe0 = 0.0  # gravitational energy at the origin [erg/cm]
        self.scale0 = 0.0  # kinetic, rotational and elastic energy at the origin [erg/cm]

    def __call__(self) -> tuple[float, float]:
        """(balance error [erg/cm], energy scale [erg/cm]); the first call fixes the origin."""
        e = self.sim.energy
        total = e[E_KIN] + e[E_ROT] + e[E_GRAV] + e[E_ELASTIC]
        if self.e0 is None:
            self.e0 = float(total + e[E_DISS] - e[E_WORK])
            self.pe0 = float(e[E_GRAV])
            self.scale0 = float(e[E_KIN] + e[E_ROT] + e[E_ELASTIC])
        err = float(total + e[E_DISS] - e[E_WORK] - self.e0)
        # a region's term is negative where points joined it with energy: that entered too
        return err, self.energy_in() + sum(abs(float(e[c])) for c in BOOKED.values())

    @property
    def started(self) -> bool:
        return self.e0 is not None

    def relative(self) -> float:
        """|error| / scale [-]; an error with no scale to measure it by counts as 1."""
        err, scale = self()
        return abs(err) / max(scale, abs(err)) if err else 0.0

    def restart(self) -> None:
        """The balance starts again now (the bonding instant): the preparation's record
        restarts change the springs' energy outside the law, and nothing books them."""
        e = self.sim.energy
        for c in (E_DISS, E_WORK, *BOOKED.values()):
            e[c] = 0.0
        self.e0 = None

    def shift(self, potential: float) -> None:
        """Gravity switched at fixed positions changed the potential by ``potential`` [erg/cm]
        at once: the origin and the released potential count from the new field on."""
        if self.e0 is not None:
            self.e0 += potential
            self.pe0 += potential

    def terms(self) -> dict[str, float]:
        """The booked energies and the external work so far [erg/cm]."""
        e = self.sim.energy
        out = {name: float(e[c]) for name, c in BOOKED.items()}
        out["external_work"] = float(e[E_WORK])
        return out

    def energy_in(self) -> float:
        """Every energy that entered the system [erg/cm]: the origin's kinetic and elastic
        energy, gravitational energy released, and the work of walls, loads and constraints."""
        e = self.sim.energy
        return self.scale0 + max(0.0, self.pe0 - float(e[E_GRAV])) + max(0.0, float(e[E_WORK]))
