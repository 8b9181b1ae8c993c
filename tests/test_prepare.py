"""prepare() and plan_many() answer exactly as plan() does, query after query."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import box

from esovg_drive import METHODS, plan, plan_many, prepare
from esovg_drive.bench.fields import random_field


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("check", [True, False])
def test_prepared_queries_match_plan(method: str, check: bool) -> None:
    scene = random_field(25, seed=4)
    region = box(-10, -10, 510, 510)
    prepared = prepare(scene.obstacles, region, check=check)
    rng = np.random.default_rng(0)
    goals = [tuple(rng.uniform(0, 500, 2)) for _ in range(6)] + [scene.goal]
    for goal in goals:
        alone = plan(scene.start, goal, scene.obstacles, method=method, region=region)
        again = prepared.plan(scene.start, goal, method=method)
        assert again.status is alone.status
        assert again.length == alone.length or (
            math.isinf(again.length) and math.isinf(alone.length)
        )
        np.testing.assert_array_equal(again.path, alone.path)
        assert again.considered == alone.considered
    many = plan_many(scene.start, goals, scene.obstacles, method=method, region=region)
    assert [r.length for r in many] == [
        prepared.plan(scene.start, g, method=method).length for g in goals
    ]


def test_prepared_rejects_bad_queries() -> None:
    prepared = prepare([box(1, -1, 3, 2)])
    with pytest.raises(ValueError, match="goal"):
        prepared.plan((0, 0), (np.nan, 0))
    with pytest.raises(ValueError, match="rho"):
        prepared.plan((0, 0), (4, 0), rho=95)
    with pytest.raises(ValueError, match=r"goals\[1\]"):
        plan_many((0, 0), [(4, 0), (1, 2, 3)], [box(1, -1, 3, 2)])
