"""The optimiser against an exact external optimum: one-axis rail moves against Ruckig.

A rail moving rest to rest under speed, acceleration and jerk limits has a known minimum time
(Ruckig's time-optimal profile, bang-bang in jerk). Our timing keeps the jerk continuous, so it
can approach that time only from above; these tests hold the gap small from a 5 cm move to a
250 m one (the long moves test the optimiser's scaling), and check that the lower bound is
never above the exact optimum.
"""

from __future__ import annotations

import pytest
from conftest import rail_robot, ruckig_duration

import planner

#: Largest accepted t_f / Ruckig − 1 (issue 10's target).
RAIL_GAP = 3e-3


@pytest.mark.slow
@pytest.mark.parametrize(
    ("d", "v", "a", "j"),
    [
        (0.05, 1.0, 2.0, 10.0),  # jerk only: neither speed nor acceleration limit binds
        (0.6, 1.0, 2.0, 10.0),  # the acceleration limit just binds
        (2.0, 1.0, 2.0, 10.0),
        (100.0, 1.0, 2.0, 10.0),
        (250.0, 1.0, 2.0, 10.0),
        (8.0, 0.5, 4.0, 2.0),  # jerk-dominated: the acceleration limit never binds
    ],
)
def test_rail_plan_within_target_of_ruckig(tmp_path, d, v, a, j) -> None:
    robot = rail_robot(tmp_path, d, v, a, j)
    plan = planner.plan(robot, options=planner.PlanOptions(simulate=False))
    exact = ruckig_duration(d, v, a, j)
    assert plan.verification.ok
    # The dense check sees what the independent verification sees: no candidate that passed
    # it was refused (its grid is dense in the short knot spans at the ends of a long move).
    assert not [w for w in plan.warnings if "verification failed" in w], plan.warnings
    assert plan.t_f >= exact * (1 - 1e-9)  # nothing beats the exact optimum
    assert plan.t_f / exact - 1 <= RAIL_GAP
    assert plan.lower_bound <= exact * (1 + 1e-9)
    # An active jerk limit is not modelled along the path by the bound: said so.
    active_jerk = [n for n in plan.active_limits if n.startswith("jerk")]
    assert plan.uncertified_active == active_jerk
