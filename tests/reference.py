"""The brute-force oracle under its old name: ``reference_plan`` is the exact reference.

It was a GEOS-predicate brute force, which misjudges points on edges of overlapping
obstacles (the union's rounded vertices move its boundary by an ulp); it is now the exact
integer-arithmetic planner of ``tests/exact_reference.py``, with the same signature.
"""

from __future__ import annotations

from exact_reference import reference_plan

__all__ = ["reference_plan"]
