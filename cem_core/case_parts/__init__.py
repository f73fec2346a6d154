"""The parts of the case schema, one module a part; :mod:`cem_core.case` assembles them into
the :class:`~cem_core.case.Case` and is the one place to import any of them from.

- :mod:`~cem_core.case_parts.fields`: the strict base model and the constrained floats;
- :mod:`~cem_core.case_parts.contacts`: the contact constants and the re-anchoring option;
- :mod:`~cem_core.case_parts.generators`: the generators that lay the discs;
- :mod:`~cem_core.case_parts.elements`: the materials, the discs and what ``elements`` holds;
- :mod:`~cem_core.case_parts.boundary`: walls, loads and constraints;
- :mod:`~cem_core.case_parts.stages`: the stages, their stop rules and the preparation;
- :mod:`~cem_core.case_parts.output`: what a run writes, the P-H probe and the guards.
"""
