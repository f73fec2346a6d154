"""Units of a case: each field of :mod:`cem_core.case` declares its own, and one walk over
the validated model converts every declared float between SI and CGS.

The declaration sits beside the field because converting by field name cannot tell a load's
``start`` (a time) from a chain's ``start`` (a point). The rule: a :class:`Unit` in a field's
annotation applies to every float beneath it, a nearer one winning (``(vx, vy, omega)``);
every float field carries one, :data:`DIMENSIONLESS` included, and ``tests/unit/test_units.py``
fails on any that does not; an int is a count, index or seed and carries none.

Forces, torques and energies are per unit depth (1 cm in CGS, 1 m in SI). A value is scaled
by a power of ten on its shortest decimal (its repr), so an SI document gives the same bits
as the CGS document that writes the same quantity, and CGS -> SI -> CGS returns the same bits
for every float of at most 15 significant digits (DBL_DIG: any value written by hand). A
float of 16-17 digits comes back within 2 ulp: one SI float may stand for two CGS floats.
"""

from __future__ import annotations

import functools
import types
from dataclasses import dataclass
from decimal import Decimal
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema


@dataclass(frozen=True)
class Unit:
    """A field's CGS unit; an SI value x 10**exponent is the CGS value."""

    cgs: str
    si: str
    exponent: int

    def __get_pydantic_json_schema__(
        self, schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        return {**handler(schema), "unit": self.cgs}  # the published case schema shows it


DIMENSIONLESS = Unit("1", "1", 0)
ANGLE = Unit("rad", "rad", 0)
DEGREE = Unit("deg", "deg", 0)
TIME = Unit("s", "s", 0)
ANGULAR_VELOCITY = Unit("rad/s", "rad/s", 0)
RATE = Unit("1/s", "1/s", 0)
LENGTH = Unit("cm", "m", 2)
VELOCITY = Unit("cm/s", "m/s", 2)
ACCELERATION = Unit("cm/s^2", "m/s^2", 2)
DENSITY = Unit("g/cm^3", "kg/m^3", -3)
STIFFNESS = Unit("dyn/cm^3", "N/m^3", -1)  # kn, ks: force per area per length
STRESS = Unit("dyn/cm^2", "Pa", 1)
FORCE = Unit("dyn/cm", "N/m", 3)
TORQUE = Unit("dyn cm/cm", "N m/m", 5)
ENERGY = Unit("erg/cm", "J/m", 5)


def scale(value: float, exponent: int) -> float:
    """``value`` x 10**exponent, rounded once from the shortest decimal of ``value``."""
    if exponent == 0:
        return value
    return float(Decimal(repr(value)).scaleb(exponent))


def si_to_cgs(case: BaseModel) -> dict[str, Any]:
    """The fields set in ``case`` (validated, values in SI) as a case dict in CGS."""
    return {**_model(case, 1), "units": "cgs"}


def cgs_to_si(case: BaseModel) -> dict[str, Any]:
    """The fields set in ``case`` (validated, values in CGS) as a case dict in SI."""
    return {**_model(case, -1), "units": "si"}


def unit_of(metadata: Any) -> Unit | None:
    """The Unit among a field's or an ``Annotated``'s metadata, if any."""
    return next((m for m in metadata if isinstance(m, Unit)), None)


def _model(m: BaseModel, sign: int) -> dict[str, Any]:
    # Only the fields the document set: a default is a CGS quantity whatever the document's units.
    return {
        name: _value(getattr(m, name), tp, unit, sign)
        for name, tp, unit in _fields(type(m))
        if name in m.model_fields_set
    }


@functools.cache
def _fields(model: type[BaseModel]) -> tuple[tuple[str, Any, Unit | None], ...]:
    """(name, annotation, unit) of each field, once per model (a case may list 1e5 elements)."""
    return tuple(
        (name, info.annotation, unit_of(info.metadata)) for name, info in model.model_fields.items()
    )


def _value(v: Any, tp: Any, unit: Unit | None, sign: int) -> Any:
    if isinstance(v, BaseModel):
        return _model(v, sign)
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        return _value(v, args[0], unit_of(tp.__metadata__) or unit, sign)
    if origin in (Union, types.UnionType):
        return _value(v, next(a for a in args if _holds(a, v)), unit, sign)
    if isinstance(v, tuple):
        each = [args[0]] * len(v) if args[-1] is Ellipsis else args
        return [_value(x, t, unit, sign) for x, t in zip(v, each, strict=True)]
    if isinstance(v, list):
        return [_value(x, args[0], unit, sign) for x in v]
    if isinstance(v, dict):
        return {k: _value(x, args[1], unit, sign) for k, x in v.items()}
    if isinstance(v, float) and unit is not None:
        return scale(v, sign * unit.exponent)
    return v


def _holds(tp: Any, v: Any) -> bool:
    """Whether the validated value ``v`` is of the union member ``tp``."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        return _holds(args[0], v)
    if origin is Literal:
        return v in args
    if origin in (Union, types.UnionType):
        return any(_holds(a, v) for a in args)
    return isinstance(v, origin or tp)
