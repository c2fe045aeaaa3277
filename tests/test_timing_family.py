"""The timing-family interface: a warm start fitted to a profile, for every family.

Oracles: a curve of the family itself must be recovered exactly by the least-squares fit, and
the B-spline's own fit (its basis matrix) must agree with the generic affine fit of the base
class, two independent computations of the same least-squares problem.
"""

from __future__ import annotations

import numpy as np

from planner.timing import BSplineTiming, PaperTiming, Timing

GAMMA_END = 2.0  # unit of γ
TAU = np.linspace(0.0, 1.0, 400)


def test_paper_family_recovers_its_own_curve() -> None:
    family = PaperTiming(GAMMA_END)
    y0 = family.initial_guess(seed=3)
    curve = np.ravel(family.derivatives(y0, TAU)[0])
    fitted = np.ravel(family.derivatives(family.fit(TAU, curve), TAU)[0])
    np.testing.assert_allclose(fitted, curve, rtol=0, atol=1e-9 * GAMMA_END)


def test_bspline_fit_agrees_with_the_generic_affine_fit() -> None:
    family = BSplineTiming(GAMMA_END, 16)
    # A monotone target from rest to rest (degree-7 smoothstep, written out): the B-spline's
    # fit keeps its control points monotone, which changes nothing here.
    target = GAMMA_END * TAU**4 * (35 - 84 * TAU + 70 * TAU**2 - 20 * TAU**3)
    own = np.ravel(family.derivatives(family.fit(TAU, target), TAU)[0])
    generic = np.ravel(family.derivatives(Timing.fit(family, TAU, target), TAU)[0])
    np.testing.assert_allclose(own, generic, rtol=0, atol=1e-9 * GAMMA_END)
    assert np.abs(own - target).max() < 1e-3 * GAMMA_END  # and it is a close fit
