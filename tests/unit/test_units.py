"""Units: every float of the case declares one, and SI documents load to the CGS bits."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from typing import Annotated, Any, get_args, get_origin

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

import cem_core.units
from cem_core import example_case, list_examples, load_case
from cem_core.case import Case, Chain, Constraint, Element, Load, Stop
from cem_core.errors import CaseError
from cem_core.units import (
    ANGULAR_VELOCITY,
    LENGTH,
    TIME,
    VELOCITY,
    Unit,
    cgs_to_si,
    scale,
    unit_of,
)

EXPONENTS = sorted({u.exponent for u in vars(cem_core.units).values() if isinstance(u, Unit)})


def leaves(
    tp: Any, unit: Unit | None = None, path: str = ""
) -> Iterator[tuple[str, Any, Unit | None]]:
    """(path, leaf type, unit in force) for every scalar leaf of a type, models entered."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:
        yield from leaves(args[0], unit_of(tp.__metadata__) or unit, path)
    elif isinstance(tp, type) and issubclass(tp, BaseModel):
        for name, info in tp.model_fields.items():
            yield from leaves(info.annotation, unit_of(info.metadata), f"{tp.__name__}.{name}")
    elif tp in (float, int):
        yield path, tp, unit
    else:
        for a in args:
            yield from leaves(a, unit, path)


def units_of(model: type[BaseModel]) -> dict[str, set[Unit | None]]:
    out: dict[str, set[Unit | None]] = {}
    for path, tp, unit in leaves(model):
        if tp is float:
            out.setdefault(path, set()).add(unit)
    return out


def bits(obj: Any) -> Any:
    """``obj`` with every float replaced by its IEEE bits (so -0.0 != 0.0)."""
    if isinstance(obj, float):
        return struct.pack("<d", obj)
    if isinstance(obj, dict):
        return {k: bits(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [bits(v) for v in obj]
    return obj


def test_every_float_of_the_case_declares_a_unit() -> None:
    found = units_of(Case)
    missing = sorted(path for path, us in found.items() if None in us)
    assert missing == [], f"float fields without a Unit (cem_core/units.py rule): {missing}"
    assert len(found) > 40  # the walk reached the nested models


def test_no_unit_sits_on_an_int() -> None:
    # the converter scales floats only, so a Unit over an int would be ignored silently
    marked = sorted(path for path, tp, unit in leaves(Case) if tp is int and unit is not None)
    assert marked == []


def test_the_walk_sees_nested_and_mixed_units() -> None:
    assert units_of(Load)["Load.start"] == {TIME}
    assert units_of(Chain)["Chain.start"] == {LENGTH}
    assert units_of(Element)["Element.omega"] == {ANGULAR_VELOCITY}
    assert units_of(Constraint)["Constraint.velocity"] == {VELOCITY, ANGULAR_VELOCITY}
    assert units_of(Stop)["Stop.load_drop_after"] == {LENGTH}


def test_the_walk_finds_an_unmarked_float() -> None:
    class Bad(BaseModel):
        good: Annotated[float, LENGTH]
        bad: tuple[Annotated[float, LENGTH], float] | None = None

    assert units_of(Bad) == {"Bad.good": {LENGTH}, "Bad.bad": {LENGTH, None}}


# Decimals of at most 15 significant digits: every value written by hand (DBL_DIG).
HAND_WRITTEN = st.builds(
    lambda sign, digits, exp: float(f"{sign}{digits}e{exp}"),
    st.sampled_from(["", "-"]),
    st.integers(1, 10**15 - 1),
    st.integers(-290, 290),
)


@settings(max_examples=3000, deadline=None)
@given(HAND_WRITTEN, st.sampled_from(EXPONENTS))
def test_cgs_si_cgs_returns_the_same_bits(v: float, exponent: int) -> None:
    assert bits(scale(scale(v, -exponent), exponent)) == bits(v)


@settings(max_examples=3000, deadline=None)
@given(st.integers(1, 10**15 - 1), st.integers(-290, 290), st.sampled_from(EXPONENTS))
def test_si_text_gives_the_bits_of_the_cgs_text(digits: int, exp: int, exponent: int) -> None:
    # 0.0015 m is the float the CGS document "0.15" gives, not 0.0015 * 100.0
    assert bits(scale(float(f"{digits}e{exp}"), exponent)) == bits(
        float(f"{digits}e{exp + exponent}")
    )


@settings(max_examples=3000, deadline=None)
@given(
    st.floats(min_value=1e-290, max_value=1e290) | st.floats(min_value=-1e290, max_value=-1e-290),
    st.sampled_from(EXPONENTS),
)
def test_any_normal_float_comes_back_within_two_ulp(v: float, exponent: int) -> None:
    # a CGS float of 16-17 digits may have no SI float that maps back to it (7.348000000000001)
    assert abs(scale(scale(v, -exponent), exponent) - v) <= 2 * math.ulp(v)


def test_scale_keeps_the_sign_of_zero() -> None:
    assert bits(scale(-0.0, 2)) == bits(-0.0)


@pytest.mark.parametrize("name", list_examples())
def test_every_example_in_si_loads_to_the_cgs_case(name: str) -> None:
    cgs = load_case(example_case(name))
    si_doc = cgs_to_si(cgs)
    assert si_doc["units"] == "si"
    si = load_case(si_doc)
    # a computed CGS float of 16-17 digits may not survive SI and back (cem_core/units.py):
    # an example should write such a value to 15 digits
    assert bits(si.model_dump()) == bits(cgs.model_dump())
    kn = cgs.contacts.element_element.kn
    assert si_doc["contacts"]["element_element"]["kn"] == scale(kn, 1)  # N/m^3, not dyn/cm^3


SI_DOC: dict[str, Any] = {
    "units": "si",
    "dt": 2.5e-7,
    "duration": 0.01,
    "gravity": [0.0, -9.8],
    "materials": {"rock": {"density": 2500.0}},
    "elements": [
        {"x": 0.0, "y": 0.0008, "r": 0.0008, "vx": 0.01, "omega": 2.0, "material": "rock"},
        {"x": 0.0016, "y": 0.0008, "r": 0.0008, "material": "rock"},
    ],
    "walls": [
        {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0], "velocity": [0.0, 0.02]},
        {"name": "lid", "point": [-0.01, 0.05], "end": [0.01, 0.05]},
    ],
    "contacts": {
        "element_element": {"kn": 1.0e8, "ks": 2.5e7, "zeta_n": 0.5, "mu": 0.3, "cohesion": 1.0e4},
        "element_wall": {"kn": 2.0e8, "ks": 5.0e7},
        "walls": {"lid": {"kn": 3.0e8, "ks": 0.0, "cohesion": 20.0}},
        "pairs": [{"materials": ["rock", "rock"], "kn": 5.0e7, "ks": 1.0e7, "cohesion": 0.5}],
    },
    "loads": [{"element": 1, "force": [0.0, -0.15], "torque": 2.0e-5, "start": 0.01, "ramp": 0.04}],
    "constraints": [{"elements": [0], "fix": ["x", "rotation"], "velocity": [0.03, 0.0, 1.5]}],
    "stages": [
        {
            "name": "push",
            "duration": 0.005,
            "gravity": [0.0, -1.0],
            "walls": {"lid": {"velocity": [0.0, -0.01], "touch": True}},
            "stop": {"wall_travel": ["lid", 0.002], "load_drop": 0.3, "load_drop_after": 0.0005},
        }
    ],
    "stop": {"kinetic_below": 1.0e-10},
    "guards": {"impact_speed": 0.05, "theta_max": 1.2, "energy_growth": 5.0},
    "ph": {"wall": "lid", "base": "floor"},
}

# The same case as written in CGS: the factors of cem_core/units.py checked by hand.
CGS_DOC: dict[str, Any] = {
    "dt": 2.5e-7,
    "duration": 0.01,
    "gravity": [0.0, -980.0],
    "materials": {"rock": {"density": 2.5}},
    "elements": [
        {"x": 0.0, "y": 0.08, "r": 0.08, "vx": 1.0, "omega": 2.0, "material": "rock"},
        {"x": 0.16, "y": 0.08, "r": 0.08, "material": "rock"},
    ],
    "walls": [
        {"name": "floor", "point": [0.0, 0.0], "normal": [0.0, 1.0], "velocity": [0.0, 2.0]},
        {"name": "lid", "point": [-1.0, 5.0], "end": [1.0, 5.0]},
    ],
    "contacts": {
        "element_element": {"kn": 1.0e7, "ks": 2.5e6, "zeta_n": 0.5, "mu": 0.3, "cohesion": 1.0e5},
        "element_wall": {"kn": 2.0e7, "ks": 5.0e6},
        "walls": {"lid": {"kn": 3.0e7, "ks": 0.0, "cohesion": 200.0}},
        "pairs": [{"materials": ["rock", "rock"], "kn": 5.0e6, "ks": 1.0e6, "cohesion": 5.0}],
    },
    "loads": [{"element": 1, "force": [0.0, -150.0], "torque": 2.0, "start": 0.01, "ramp": 0.04}],
    "constraints": [{"elements": [0], "fix": ["x", "rotation"], "velocity": [3.0, 0.0, 1.5]}],
    "stages": [
        {
            "name": "push",
            "duration": 0.005,
            "gravity": [0.0, -100.0],
            "walls": {"lid": {"velocity": [0.0, -1.0], "touch": True}},
            "stop": {"wall_travel": ["lid", 0.2], "load_drop": 0.3, "load_drop_after": 0.05},
        }
    ],
    "stop": {"kinetic_below": 1.0e-5},
    "guards": {"impact_speed": 5.0, "theta_max": 1.2, "energy_growth": 5.0},
    "ph": {"wall": "lid", "base": "floor"},
}


def test_an_si_document_is_the_cgs_document_of_the_same_quantities() -> None:
    si, cgs = load_case(SI_DOC), load_case(CGS_DOC)
    assert bits(si.model_dump()) == bits(cgs.model_dump())
    assert si.loads[0].start == 0.01  # a time, not the length Chain.start
    assert si.stages[0].stop is not None and si.stages[0].stop.load_drop_after == 0.05
    assert cgs_to_si(cgs) == SI_DOC


def test_a_numeric_string_in_si_is_converted_too() -> None:
    # pydantic reads "0.0008" as a float; SI values are scaled after that, never before
    case = load_case(SI_DOC, ['elements[0].r="0.0008"'])
    assert isinstance(case.elements, list) and case.elements[0].r == 0.08


def test_an_si_chain_start_is_a_length() -> None:
    chain = {"generator": "chain", "n": 3, "radius": 0.0008, "start": [0.01, -0.02]}
    case = load_case({**SI_DOC, "elements": chain, "loads": [], "constraints": []})
    assert isinstance(case.elements, Chain) and case.elements.start == (1.0, -2.0)


def test_an_si_case_object_converts_only_what_it_set() -> None:
    si = Case.model_validate(SI_DOC)  # not loaded: values still in SI, defaults in CGS
    assert load_case(si).model_dump() == load_case(SI_DOC).model_dump()
    assert load_case(SI_DOC).materials["rock"].density == 2.5


@pytest.mark.parametrize(
    ("key", "value"),
    [("elements[0].r", '"wide"'), ("loads[0].start", "-1"), ("stages[0].stop.wall_travel", "[1]")],
)
def test_a_bad_si_field_reads_as_in_cgs(key: str, value: str) -> None:
    errors = {}
    for units, doc in (("si", SI_DOC), ("cgs", CGS_DOC)):
        with pytest.raises(CaseError) as exc:
            load_case(doc, [f"{key}={value}"])
        errors[units] = exc.value.errors
    assert errors["si"] == errors["cgs"]
    assert errors["si"] and all(e["field"].startswith(key) for e in errors["si"])
