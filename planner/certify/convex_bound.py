"""The convex bound: path-following minimum time as a convex program, with the RMS current.

The formulation of Verscheure, Demeulenaere, Swevers, De Schutter and Diehl (*Time-optimal
path tracking for robots: a convex optimization approach*, IEEE TAC 2009), extended with the
drive model, on the γ grid of the TOPP-RA bound (planner.certify.toppra_bound) and with its
refined chord domain X. It keeps every limit the TOPP-RA relaxation keeps, and the RMS current,
which that one drops.

**Unknowns** on the TOPP-RA bound's uniform grid with its first and last stage each split in
END_SPLIT (γ_0 … γ_K, stage widths Δ_k, written Δ below): b_k (γ̇² at node k, b_0 = b_K = 0),
the stage acceleration a_k = (b_k+1 − b_k) / (2Δ) (linear in b), a speed r_k standing for √b_k,
the stage times t_k, one variable p per concave friction or contact term per node, the
current I_k of each drive with an RMS limit, its heat h_k per stage, and the time T.

**Constraints**, each holding at every real rest-to-rest motion of the path (with r = √b,
p at the term's true value, t_k its real stage time, T = t_f), up to the γ discretisation:

* 0 <= b_k <= X_k, X the TOPP-RA bound's refined chord domain (an upper bound on γ̇² for every
  real motion, see that module), which also carries the joint and tool speed caps; at the
  nodes added in the end stages, the speed bound x̄ itself.
* r_k in the convex hull of the graph of √b on [0, X_k]: r_k <= √b_k (√ is concave: r below
  each of its tangents) and r_k >= b_k / √X_k (its chord).
* Stage times: t_k >= 2Δ / (r_k + r_k+1), the time of a stage with γ̈ constant (convex in r:
  t above each tangent). The first stage instead gets t_0 >= Δ / r_1 + r_1 / (2 ū), the
  least time to reach γ = Δ at speed r_1 from rest when the acceleration there is at most ū,
  the largest the kept limits allow at rest (accelerate at ū up to r_1, then hold it); the
  last stage the same with the largest deceleration at rest at the end. Where the node-0
  limits cap γ̈ at ū, r_1² <= 2Δū, so this is never tighter than 2Δ / r_1 (equal at
  r_1² = 2Δū); a strong drive that reaches the speed limit within the stage takes about Δ / r_1,
  which the stage form would overstate twofold. This is the counterpart of the TOPP-RA bound's
  end-stage correction; splitting the end stages leaves the stage form's error on the
  next few (short) stages only.
* T >= Σ t_k.
* Joint accelerations |q'_j a_k + q''_j b_k| <= ā_j: linear, exact.
* Torque-like limits (torque, current, voltage through the current-rate limit), exactly as
  the TOPP-RA relaxation states them (planner.model.limits ``TorqueLike``): at node k (the
  collocation scheme: stage k's constraints at its first point),
  −B <= m a_k + c b_k + g + f(r_k) <= B, with the friction and contact terms
  f = Σ σ w φ(r). Viscous friction and the back-EMF are linear in r and kept exactly in r.
  The Coulomb (tanh(|q'| r / ε)) and contact (|jc| r / sqrt(s r² + ε²)) terms are concave,
  increasing in r, zero at 0: each gets its own variable p, which the chord bounds below
  (p >= φ(√X) r / √X) and every tangent above (p <= tangents of φ at r). So friction is no
  fixed reserve: a term that helps the drive can be as large as its tangents allow, one that
  loads it as small as its chord, as in the TOPP-RA relaxation's linear bounds.
  The voltage's L dI/dt is bounded by L İ̄ where a current-rate limit exists (the same
  ``TorqueLike`` bound); without one that voltage limit is dropped, as there.
* RMS current, Ī_rms per drive: Σ_k h_k <= Ī_rms² T with h_k >= 2Δ I_k² / (r_k + r_k+1), the
  heat of stage k at its first node's current (I_k = T_c,k / (N K_m), T_c the drive torque
  with the same friction and contact variables), each term quadratic-over-linear, convex in
  (I, r). A real motion meets it with T = t_f: Σ_k I_k² t_k is the discretised ∫ I² dt, at
  most Ī_rms² t_f.

**Solution: an outer approximation by cutting planes.** Every convex constraint above (√b
concave, 2/(r + r') and the end stages' time convex, the friction terms concave, I²/σ convex)
is replaced by finitely many of its tangent planes, each implied by the constraint itself: the
LP's feasible set contains the convex set, which contains every real motion. So the optimum of
*every* LP of the sequence is a lower bound on the minimum time (up to the discretisation),
even if the loop stops early. HiGHS solves the LP; cuts at the current optimum are added where
it violates a convex constraint, and the LP re-solved (warm) until its optimum moves by less
than a relative tolerance, or the iteration or time cap is reached; the largest optimum is
reported. Only an optimal LP counts: a HiGHS status other than optimal ends the loop with the
optimum before it.

**Where the cuts go.** Kelley's loop alone converges slowly on the RMS limit (it couples every
stage). So IPOPT first solves the convex problem itself (smooth constraints, exact Hessians,
from the TOPP-RA optimum), and the first LP gets the tangents of every convex constraint at its
solution: at a convex optimum, the same multipliers satisfy the LP's optimality conditions, so
the LP's optimum equals the convex one, and the loop then only corrects IPOPT's tolerance. If
IPOPT fails, the first cuts go along the TOPP-RA optimum and slower copies of it, with the
friction terms' tangents at fixed speeds (IPOPT's problem has the exact terms; those rows
would only enlarge its linear systems). IPOPT only places cuts: the bound is the LP's optimum
either way.

**Discretisation.** As for the TOPP-RA bound, the constraints hold at the grid points only and
γ̈ is constant per stage, so the optimum is a bound up to an O(Δ) error, measured by solving
on a second grid (see planner.certify.bound).

**What is dropped**: jerk, the current rate (except inside the voltage bound), the drive
power, as in the TOPP-RA relaxation. The current rate would have a linear form here (the
change of T_c between neighbouring stages at most N K_m İ̄ times the time between them), but
it tightens the bound far less than it slows the solvers (README, "Lower bound").
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import casadi as ca
import highspy
import numpy as np
import scipy.sparse

from planner.certify.toppra_bound import (
    TANGENT_POINTS,
    GridBound,
    _friction_terms,
    _relaxations,
    _Term,
    speed_bound,
)
from planner.errors import SolverError
from planner.model.limits import AccelerationBound, RmsCurrent, TorqueLike
from planner.path.dynamics import PathDynamics

log = logging.getLogger(__name__)

#: Relative change of the LP optimum below which the cutting-plane loop stops.
CUT_TOLERANCE = 1e-5

#: Largest number of LP solves of the cutting-plane loop.
MAX_ITERATIONS = 60

#: Wall-time cap of the cutting-plane loop (s); the last LP optimum stands.
TIME_LIMIT_S = 30.0

#: A convex constraint violated by less than this (relative to its scale) gets no cut.
CUT_VIOLATION = 1e-9

#: Each end stage is split into this many (planner.certify.convex_bound module docstring).
END_SPLIT = 16

#: Tangent points of the concave friction terms, as fractions of √X, in the first LP.
FRICTION_TANGENTS = (*TANGENT_POINTS, 0.0)

#: Time scalings of the starting profile at which the first LP gets its cuts.
SLOWDOWNS = (0.9, 1.0, 1.1, 1.2, 1.35, 1.5, 1.8)

#: IPOPT's options for the guide (planner.optimise.problem.IPOPT_DEFAULTS, quieter).
GUIDE_IPOPT = {"print_level": 0, "sb": "yes", "tol": 1e-7, "max_iter": 500, "mumps_pivot_order": 0,
               "mu_strategy": "adaptive"}

#: HiGHS feasibility tolerances (rows scaled to a largest coefficient of 1).
LP_TOL = 1e-7


@dataclass
class ConvexBound:
    """The convex bound's optimum on one grid.

    Attributes:
        t_f: The last LP optimum (s): a lower bound on the minimum time, up to discretisation.
        gamma: The grid (N,).
        sd: The LP optimum's γ̇ = √b at the grid points (N,), unit of γ per s.
        kept: The limits it keeps, ``kind[joint]``.
        iterations: LP solves.
        history: The LP optimum after each solve (s), non-decreasing.
        converged: True if the loop stopped on its tolerance, not on a cap.
        solve_time_s: Wall time (s), building and solving.
        rms: Per RMS-limited drive, ``rms_current[joint]``: the RMS current of the optimum's
            heat, sqrt(Σ h / T) (A).
    """

    t_f: float
    gamma: np.ndarray
    sd: np.ndarray
    kept: list[str]
    iterations: int
    history: list[float]
    converged: bool
    solve_time_s: float
    rms: dict[str, float] = field(default_factory=dict)


class _Rows:
    """Sparse rows lo <= A v <= hi, accumulated as triplets."""

    def __init__(self) -> None:
        self.r: list[np.ndarray] = []
        self.c: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.lo: list[np.ndarray] = []
        self.hi: list[np.ndarray] = []
        self.n = 0

    def add(self, terms: list[tuple[np.ndarray, np.ndarray]], lo: np.ndarray,
            hi: np.ndarray) -> None:
        """Add len(lo) rows: row i is Σ over terms (cols, vals) of vals[i] v[cols[i]]."""
        m = max(np.size(lo), np.size(hi), *(np.size(c) for c, _ in terms))
        idx = self.n + np.arange(m)
        for cols, vals in terms:
            self.r.append(idx)
            self.c.append(np.broadcast_to(cols, (m,)).astype(np.int64))
            self.v.append(np.broadcast_to(np.asarray(vals, dtype=float), (m,)).copy())
        self.lo.append(np.broadcast_to(np.asarray(lo, dtype=float), (m,)).copy())
        self.hi.append(np.broadcast_to(np.asarray(hi, dtype=float), (m,)).copy())
        self.n += m

    def add_row(self, cols: np.ndarray, vals: np.ndarray, lo: float, hi: float) -> None:
        """Add one row Σ vals[i] v[cols[i]]."""
        self.r.append(np.full(cols.size, self.n))
        self.c.append(np.asarray(cols, dtype=np.int64))
        self.v.append(np.asarray(vals, dtype=float))
        self.lo.append(np.array([lo], dtype=float))
        self.hi.append(np.array([hi], dtype=float))
        self.n += 1

    def matrix(self, ncol: int) -> tuple[scipy.sparse.csr_matrix, np.ndarray, np.ndarray]:
        """(A, lo, hi), each row scaled by its largest coefficient."""
        if not self.n:
            return scipy.sparse.csr_matrix((0, ncol)), np.zeros(0), np.zeros(0)
        a = scipy.sparse.coo_matrix(
            (np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
            shape=(self.n, ncol)).tocsr()
        lo, hi = np.concatenate(self.lo), np.concatenate(self.hi)
        scale = np.asarray(abs(a).max(axis=1).todense()).ravel()
        scale = np.where(scale > 0, scale, 1.0)
        d = scipy.sparse.diags(1.0 / scale)
        return (d @ a).tocsr(), lo / scale, hi / scale


class _Layout:
    """Column indices of the unknowns."""

    def __init__(self, n: int, friction: int, rms: int) -> None:
        k = n - 1
        self.n, self.k = n, k
        self.beta = np.arange(n)  # b = X β
        self.rho = n + np.arange(n)  # r = √X ρ
        self.t = 2 * n + np.arange(k)  # stage times (s)
        start = 2 * n + k
        # p per friction term and node (collocation nodes 0 … K−1).
        self.p = [start + i * k + np.arange(k) for i in range(friction)]
        start += friction * k
        self.cur = [start + i * k + np.arange(k) for i in range(rms)]  # currents (A)
        start += rms * k
        self.heat = [start + i * k + np.arange(k) for i in range(rms)]  # heat (A² s)
        start += rms * k
        self.T = start
        self.size = start + 1


def _phi(t: _Term, r: np.ndarray) -> np.ndarray:
    """φ as a function of the speed r = √x (concave, increasing, φ(0) = 0)."""
    return t.phi(r * r)


def _dphi_dr(t: _Term, r: np.ndarray) -> np.ndarray:
    """dφ/dr."""
    if t.kind == "tanh":
        th = np.tanh(t.param * r)
        return t.param * (1.0 - th * th)
    if t.kind == "sqrt":
        return np.ones_like(r)
    return t.eps**2 / (t.param * r * r + t.eps**2) ** 1.5


def _end_time(delta: float, r: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    """g(r) = Δ/r + r/(2u) and g'(r): the least time over Δ from rest to speed r (r² <= 2uΔ).

    Accelerating at the largest acceleration u available at rest up to r, then holding r.
    """
    r = np.maximum(r, 1e-12)
    half = 0.0 if not np.isfinite(u) else 0.5 / u
    return delta / r + half * r, -delta / r**2 + half


def _rest_acceleration(v: dict[str, np.ndarray], rel: list, node: int, sign: float) -> float:
    """The largest sign·γ̈ the kept limits allow at rest (γ̇ = 0) at a node (unit of γ per s²).

    At rest the friction terms vanish, so each torque-like limit reads −B <= m γ̈ + g <= B and
    each acceleration limit |q' γ̈| <= ā.
    """
    best = np.inf
    for _lim, r in rel:
        if isinstance(r, TorqueLike):
            m, g = sign * v["m"][r.index][node], v["g"][r.index][node]
            if m > 0:
                best = min(best, (r.bound - g) / m)
            elif m < 0:
                best = min(best, (-r.bound - g) / m)
        elif isinstance(r, AccelerationBound):
            w = abs(v["dq"][r.index][node])
            if w > 0:
                best = min(best, r.bound / w)
    return max(best, 1e-12)


class _Problem:
    """The LP of the outer approximation, its cut generators and its HiGHS instance."""

    def __init__(self, dynamics: PathDynamics, grid: GridBound) -> None:
        # The end stages split in END_SPLIT: leaving and reaching rest are where a stage of
        # constant γ̈ misjudges the time most. The new nodes' domain is the speed bound x̄.
        g0, x0 = grid.gamma, np.asarray(grid.xdom, dtype=float)
        sub = np.linspace(0.0, 1.0, END_SPLIT + 1)[1:-1]
        head, tail = g0[0] + (g0[1] - g0[0]) * sub, g0[-2] + (g0[-1] - g0[-2]) * sub
        xh, xt = speed_bound(dynamics, head), speed_bound(dynamics, tail)
        self.gamma = np.concatenate([g0[:1], head, g0[1:-1], tail, g0[-1:]])
        n = self.gamma.size
        self.delta = np.diff(self.gamma)  # Δ_k per stage
        self.X = np.concatenate([x0[:1], xh, x0[1:-1], xt, x0[-1:]])
        self.sX = np.sqrt(self.X)
        v = dynamics.at(self.gamma)
        self.v = v
        rel = _relaxations(dynamics)
        # The largest acceleration leaving rest, and deceleration coming to rest.
        self.u_rest = (_rest_acceleration(v, rel, 0, 1.0), _rest_acceleration(v, rel, n - 1, -1.0))
        self.rms = [lim for lim, _ in rel if isinstance(lim, RmsCurrent)]
        self.kept = [lim.name for lim, r in rel if isinstance(r, TorqueLike | AccelerationBound)]
        self.kept += [lim.name for lim in self.rms]
        nq = dynamics.robot.nq
        # The concave terms (tanh, contact) per joint get p variables; sqrt terms use r.
        self.terms = {j: _friction_terms(dynamics, v, j) for j in range(nq)}
        self.pidx: dict[tuple[int, int], int] = {}
        for j, ts in self.terms.items():
            for i, t in enumerate(ts):
                if t.kind != "sqrt":
                    self.pidx[(j, i)] = len(self.pidx)
        self.L = _Layout(n, len(self.pidx), len(self.rms))
        self.rows = _Rows()
        self._base_rows(rel)

    # --- linear pieces ---------------------------------------------------------------------

    def _torque(self, j: int, back_emf: float = 0.0
                ) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
        """T_c,j (+ back-EMF torque) at nodes 0 … K−1 as (terms, constant)."""
        L, k, v, d = self.L, self.L.k, self.v, self.delta
        m, c, g = v["m"][j][:k], v["c"][j][:k], v["g"][j][:k]
        X = self.X
        # m a_k + c b_k, a_k = (X_k+1 β_k+1 − X_k β_k) / (2Δ)
        terms = [(L.beta[:k], c * X[:k] - m * X[:k] / (2 * d)),
                 (L.beta[1:], m * X[1:] / (2 * d))]
        lin_r = np.zeros(k)
        for i, t in enumerate(self.terms[j]):
            sw = (t.sign * t.weight)[:k]
            if t.kind == "sqrt":
                lin_r += sw
            else:
                terms.append((L.p[self.pidx[(j, i)]], sw))
        if back_emf:
            lin_r += back_emf * np.abs(v["dq"][j][:k]) * np.sign(v["dq"][j][:k])
        terms.append((L.rho[:k], lin_r * self.sX[:k]))
        return terms, g

    def _base_rows(self, rel: list) -> None:
        L, k, rows, v = self.L, self.L.k, self.rows, self.v
        X, sX = self.X, self.sX
        for _lim, r in rel:
            if isinstance(r, TorqueLike):
                terms, g = self._torque(r.index, r.back_emf)
                rows.add(terms, -r.bound - g, r.bound - g)
            elif isinstance(r, AccelerationBound):
                j, d = r.index, self.delta
                dq, ddq = v["dq"][j][:k], v["ddq"][j][:k]
                rows.add([(L.beta[:k], ddq * X[:k] - dq * X[:k] / (2 * d)),
                          (L.beta[1:], dq * X[1:] / (2 * d))], -r.bound, r.bound)
        # r >= b / √X: ρ >= β.
        rows.add([(L.rho, 1.0), (L.beta, -1.0)], 0.0, np.inf)
        # T >= Σ t.
        rows.add_row(np.concatenate([[L.T], L.t]), np.concatenate([[1.0], -np.ones(L.k)]),
                     0.0, np.inf)
        # Friction terms: p >= chord (their tangents are cuts: friction_tangents).
        for (j, i), ip in self.pidx.items():
            t = self.terms[j][i]
            rows.add([(L.p[ip], 1.0), (L.rho[:k], -_phi(t, sX)[:k])], 0.0, np.inf)
        # Currents and the RMS rows.
        for ir, lim in enumerate(self.rms):
            terms, g = self._torque(lim.index)
            npk = lim.drive.torque_per_amp
            rows.add([(L.cur[ir], -npk), *terms], -g, -g)
            rows.add_row(np.concatenate([L.heat[ir], [L.T]]),
                         np.concatenate([np.ones(L.k), [-lim.bound**2]]), -np.inf, 0.0)

    # --- cuts ------------------------------------------------------------------------------

    def friction_tangents(self) -> None:
        """The friction terms' tangents at fixed points (FRICTION_TANGENTS of √X), for the LP.

        IPOPT's guide has the exact concave constraints instead: these rows would only add
        slacks to its linear systems.
        """
        k = self.L.k
        for (j, i) in self.pidx:
            for frac in FRICTION_TANGENTS:
                self._friction_cut(j, i, np.arange(k), np.full(k, frac))

    def _sqrt_cut(self, nodes: np.ndarray, beta0: np.ndarray) -> None:
        """ρ <= √β0 + (β − β0) / (2 √β0) at nodes (tangents of the concave √)."""
        s = np.sqrt(beta0)
        self.rows.add([(self.L.rho[nodes], 1.0), (self.L.beta[nodes], -0.5 / s)], -np.inf, 0.5 * s)

    def _friction_cut(self, j: int, i: int, nodes: np.ndarray, rho0: np.ndarray) -> None:
        """The tangents p <= φ(r0) + φ'(r0) (r − r0) at nodes, r = √X ρ."""
        t, sX = self.terms[j][i], self.sX[nodes]
        r0 = rho0 * sX
        sub = _Term(t.sign[nodes], t.weight[nodes], t.kind,
                    t.param[nodes] if np.ndim(t.param) else t.param, t.eps)
        f, df = _phi(sub, r0), _dphi_dr(sub, r0)
        p = self.L.p[self.pidx[(j, i)]][nodes]
        self.rows.add([(p, 1.0), (self.L.rho[nodes], -df * sX)], -np.inf, f - df * r0)

    def _sigma(self, k: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """r_k + r_k+1 as terms."""
        return [(self.L.rho[k], self.sX[k]), (self.L.rho[k + 1], self.sX[k + 1])]

    def _time_cut(self, k: np.ndarray, s0: np.ndarray) -> None:
        """t_k >= 4Δ/σ0 − 2Δ σ/σ0² (tangents of 2Δ/σ), interior stages."""
        d = self.delta[k]
        terms = [(self.L.t[k], 1.0)] + [(c, 2 * d / s0**2 * v) for c, v in self._sigma(k)]
        self.rows.add(terms, 4 * d / s0, np.inf)

    def _end_cut(self, last: bool, r0: float) -> None:
        """t_end >= g(r0) + g'(r0) (r − r0), the tangents of the end stages' g (convex)."""
        L, d = self.L, float(self.delta[-1 if last else 0])
        node = L.n - 2 if last else 1
        g, dg = _end_time(d, np.array([r0]), self.u_rest[int(last)])
        col = L.t[-1] if last else L.t[0]
        self.rows.add([(np.array([col]), 1.0), (np.array([L.rho[node]]), -dg * self.sX[node])],
                      g - dg * r0, np.inf)

    def _heat_cut(self, ir: int, k: np.ndarray, i0: np.ndarray, s0: np.ndarray) -> None:
        """h_k >= 2Δ (2 I0/σ0 I − I0²/σ0² σ) (tangents of 2Δ I²/σ)."""
        d = self.delta[k]
        terms = [(self.L.heat[ir][k], 1.0), (self.L.cur[ir][k], -4 * d * i0 / s0)]
        terms += [(c, 2 * d * i0**2 / s0**2 * v) for c, v in self._sigma(k)]
        self.rows.add(terms, 0.0, np.inf)

    def initial_cuts(self, sd: np.ndarray, start: dict[int, np.ndarray]) -> None:
        """Cuts along a starting profile γ̇ (the TOPP-RA optimum) and its slower copies.

        The RMS limit slows the motion down: the cuts go where the profile γ̇ / c would put
        them, for the time scalings c of SLOWDOWNS (the heat's tangents depend on I / σ
        only, and a slower copy has a smaller ratio).
        """
        L = self.L
        k = np.arange(1, L.k - 1)
        nodes = np.arange(1, L.n - 1)
        beta = np.clip(sd**2 / self.X, 0.0, 1.0)
        self._sqrt_cut(nodes, np.ones(nodes.size))
        s0 = np.maximum(sd[k] + sd[k + 1], 1e-9)
        kk = np.arange(L.k)
        sa = np.maximum(sd[kk] + sd[kk + 1], 1e-9)
        for c in SLOWDOWNS:
            self._sqrt_cut(nodes, np.maximum(beta[nodes] / c**2, 1e-6))
            self._time_cut(k, s0 / c)
            for ir, cur in start.items():
                self._heat_cut(ir, kk, cur[kk] / c, sa)
        for last in (False, True):
            node = L.n - 2 if last else 1
            for scale in (0.5, 1.0, 2.0):
                self._end_cut(last, max(sd[node], 1e-6) * scale)
        for (j, i) in self.pidx:
            self._friction_cut(j, i, kk, np.clip(np.sqrt(beta[kk]), 0.0, 1.0))

    def minimal_cuts(self) -> None:
        """The few cuts that keep the LP bounded whatever the guide: tangents at full speed."""
        L = self.L
        nodes = np.arange(1, L.n - 1)
        self._sqrt_cut(nodes, np.ones(nodes.size))
        for (j, i) in self.pidx:
            self._friction_cut(j, i, np.arange(L.k), np.ones(L.k))

    def add_cuts(self, x: np.ndarray, every: bool = False) -> int:
        """Cuts at x wherever it violates a convex constraint (everywhere if every); how many."""
        L, d, before = self.L, self.delta, self.rows.n
        tol = -np.inf if every else CUT_VIOLATION
        beta, rho = x[L.beta], x[L.rho]
        nodes = np.arange(1, L.n - 1)
        bad = rho[nodes] > np.sqrt(np.maximum(beta[nodes], 0.0)) + tol
        if bad.any():
            nd = nodes[bad]
            self._sqrt_cut(nd, np.maximum(np.maximum(beta[nd], 0.25 * rho[nd] ** 2), 1e-12))
        k = np.arange(1, L.k - 1)
        s = self.sX[k] * rho[k] + self.sX[k + 1] * rho[k + 1]
        s0 = np.maximum(s, 1e-9)
        need = 2 * d[k] / s0
        bad = x[L.t[k]] < need * (1 - tol)
        if bad.any():
            self._time_cut(k[bad], s0[bad])
        for last in (False, True):
            node = L.n - 2 if last else 1
            r0 = max(self.sX[node] * rho[node], 1e-9)
            g, _ = _end_time(float(d[-1 if last else 0]), np.array([r0]), self.u_rest[int(last)])
            if x[L.t[-1] if last else L.t[0]] < g[0] * (1 - tol):
                self._end_cut(last, r0)
        for (j, i), ip in self.pidx.items():
            kk = np.arange(L.k)
            t = self.terms[j][i]
            r = self.sX * rho
            bad = x[L.p[ip]] > _phi(t, r)[kk] + tol
            if bad.any():
                self._friction_cut(j, i, kk[bad], rho[kk[bad]])
        ka = np.arange(L.k)
        sa = np.maximum(self.sX[ka] * rho[ka] + self.sX[ka + 1] * rho[ka + 1], 1e-9)
        for ir in range(len(self.rms)):
            cur, heat = x[L.cur[ir]], x[L.heat[ir]]
            need = 2 * d * cur**2 / sa  # d: every stage's Δ_k
            bad = heat < need - tol * max(float(need.max(initial=0.0)), 1e-12)
            if bad.any():
                self._heat_cut(ir, ka[bad], cur[bad], sa[bad])
        return self.rows.n - before

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Column bounds."""
        L = self.L
        lo, hi = np.zeros(L.size), np.full(L.size, np.inf)
        hi[L.beta] = 1.0
        hi[L.rho] = 1.0
        for idx in (L.beta, L.rho):
            hi[idx[[0, -1]]] = 0.0
        for (j, i), ip in self.pidx.items():
            t = self.terms[j][i]
            hi[L.p[ip]] = 1.0 if t.kind == "tanh" else 1.0 / np.sqrt(t.param[: L.k])
        for c in L.cur:
            lo[c] = -np.inf
        return lo, hi


class _Highs:
    """One HiGHS instance: the first LP passed whole, cuts added as rows, warm re-solves."""

    def __init__(self, prob: _Problem) -> None:
        self.h = highspy.Highs()
        self.h.setOptionValue("output_flag", False)
        self.h.setOptionValue("threads", 1)  # as planner.numerics.slp: no lingering worker
        for name in ("primal_feasibility_tolerance", "dual_feasibility_tolerance"):
            self.h.setOptionValue(name, LP_TOL)
        self.prob = prob
        a, lo, hi = prob.rows.matrix(prob.L.size)
        col_lo, col_hi = prob.bounds()
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        n = prob.L.size
        lp.num_col_, lp.num_row_ = n, a.shape[0]
        cost = np.zeros(n)
        cost[prob.L.T] = 1.0
        lp.col_cost_ = cost
        lp.col_lower_ = np.where(np.isfinite(col_lo), col_lo, -inf)
        lp.col_upper_ = np.where(np.isfinite(col_hi), col_hi, inf)
        lp.row_lower_ = np.where(np.isfinite(lo), lo, -inf)
        lp.row_upper_ = np.where(np.isfinite(hi), hi, inf)
        csc = a.tocsc()
        m = lp.a_matrix_
        m.format_ = highspy.MatrixFormat.kColwise
        m.num_col_, m.num_row_ = n, a.shape[0]
        m.start_ = np.asarray(csc.indptr, dtype=np.int32)
        m.index_ = np.asarray(csc.indices, dtype=np.int32)
        m.value_ = np.asarray(csc.data, dtype=float)
        self.h.passModel(lp)
        prob.rows = _Rows()  # later rows are cuts, added to HiGHS as they come

    def add_pending(self) -> None:
        """Pass the cuts accumulated since the last call."""
        rows = self.prob.rows
        if rows.n == 0:
            return
        a, lo, hi = rows.matrix(self.prob.L.size)
        inf = highspy.kHighsInf
        self.h.addRows(a.shape[0], np.where(np.isfinite(lo), lo, -inf),
                       np.where(np.isfinite(hi), hi, inf), a.nnz,
                       np.asarray(a.indptr[:-1], dtype=np.int32),
                       np.asarray(a.indices, dtype=np.int32), np.asarray(a.data, dtype=float))
        self.prob.rows = _Rows()

    def solve(self) -> tuple[float, np.ndarray] | str:
        """(optimum, solution) of the current LP, or HiGHS's status if not optimal."""
        self.h.run()
        status = self.h.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            return self.h.modelStatusToString(status)
        sol = np.asarray(self.h.getSolution().col_value)
        return float(self.h.getInfo().objective_function_value), sol


def _start_point(prob: _Problem, sd: np.ndarray, cur: dict[int, np.ndarray]) -> np.ndarray:
    """The unknowns along a profile γ̇ (the TOPP-RA optimum), for IPOPT's start."""
    L, d = prob.L, prob.delta
    x = np.zeros(L.size)
    beta = np.clip(sd**2 / prob.X, 0.0, 1.0)
    beta[[0, -1]] = 0.0
    x[L.beta], x[L.rho] = beta, np.sqrt(beta)
    sigma = np.maximum(sd[:-1] + sd[1:], 1e-9)
    x[L.t] = 2 * d / sigma
    for last in (False, True):
        node = L.n - 2 if last else 1
        x[L.t[-1] if last else L.t[0]] = _end_time(float(d[-1 if last else 0]),
                                                   np.array([max(sd[node], 1e-9)]),
                                                   prob.u_rest[int(last)])[0][0]
    r = prob.sX * x[L.rho]
    for (j, i), ip in prob.pidx.items():
        x[L.p[ip]] = _phi(prob.terms[j][i], r)[: L.k]
    for ir in range(len(prob.rms)):
        x[L.cur[ir]] = cur[ir]
        x[L.heat[ir]] = 2 * d * cur[ir] ** 2 / sigma
    heat = [x[L.heat[ir]].sum() / lim.bound**2 for ir, lim in enumerate(prob.rms)]
    x[L.T] = max([x[L.t].sum(), *heat])
    return x


def _guide(prob: _Problem, base: tuple, x0: np.ndarray) -> np.ndarray | None:
    """The convex problem solved by IPOPT, from x0: where the LP's cuts go (None on failure).

    Only a guide: the bound is the LP's optimum, sound whatever these points are. With
    the tangents of every convex constraint at the convex optimum, the LP's optimum equals
    it (the same multipliers satisfy both problems' optimality conditions).
    """
    L, d = prob.L, prob.delta
    a, lo, hi = base
    x = ca.MX.sym("x", L.size)
    csc = a.tocsc()
    A = ca.DM(ca.Sparsity(a.shape[0], a.shape[1], csc.indptr.tolist(), csc.indices.tolist()),
              csc.data)
    g, glo, ghi = [ca.mtimes(A, x)], [lo], [hi]

    def take(idx: np.ndarray) -> ca.MX:
        return x[idx.tolist()]

    nodes = np.arange(1, L.n - 1)
    g.append(take(L.beta[nodes]) - take(L.rho[nodes]) ** 2)
    glo.append(np.zeros(nodes.size))
    ghi.append(np.full(nodes.size, np.inf))
    k = np.arange(L.k)
    sigma = (take(L.rho[k]) * prob.sX[k] + take(L.rho[k + 1]) * prob.sX[k + 1]) / ca.DM(2 * d)
    inner = np.arange(1, L.k - 1)
    g.append(take(L.t[inner]) * sigma[inner.tolist()])
    glo.append(np.ones(inner.size))
    ghi.append(np.full(inner.size, np.inf))
    for last in (False, True):
        node = L.n - 2 if last else 1
        u = prob.u_rest[int(last)]
        r_end = x[int(L.rho[node])] * prob.sX[node]
        # t >= Δ/r + r/(2u), as t r >= Δ + r²/(2u) (convex, smooth at r = 0).
        de = float(d[-1 if last else 0])
        g.append(x[int(L.t[-1] if last else L.t[0])] * r_end / de
                 - 1.0 - (0.0 if not np.isfinite(u) else 0.5 / u) * r_end**2 / de)
        glo.append(np.zeros(1))
        ghi.append(np.full(1, np.inf))
    r = take(L.rho[k]) * prob.sX[k]
    for (j, i), ip in prob.pidx.items():
        t = prob.terms[j][i]
        if t.kind == "tanh":
            phi = ca.tanh(t.param[k] * r)
        else:
            phi = r / ca.sqrt(t.param[k] * r * r + t.eps**2)
        g.append(phi - take(L.p[ip]))
        glo.append(np.zeros(L.k))
        ghi.append(np.full(L.k, np.inf))
    for ir in range(len(prob.rms)):
        g.append(take(L.heat[ir]) * sigma - take(L.cur[ir]) ** 2)
        glo.append(np.zeros(L.k))
        ghi.append(np.full(L.k, np.inf))
    col_lo, col_hi = prob.bounds()
    solver = ca.nlpsol("convex_bound", "ipopt", {"x": x, "f": x[L.T], "g": ca.vertcat(*g)},
                       {"print_time": False, "ipopt": GUIDE_IPOPT})
    try:
        sol = solver(x0=np.clip(x0, col_lo, col_hi), lbx=col_lo, ubx=col_hi,
                     lbg=np.concatenate(glo), ubg=np.concatenate(ghi))
    except RuntimeError as exc:  # e.g. a NaN in an evaluation: the unguided loop follows
        log.debug("convex bound: IPOPT failed (%s)", exc)
        return None
    status = solver.stats().get("return_status", "")
    log.debug("convex bound: IPOPT %d iterations", solver.stats().get("iter_count", -1))
    log.debug("convex bound: IPOPT %s, %.9g s", status, float(sol["f"]))
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        return None
    return np.asarray(sol["x"]).ravel()


def _profile_currents(prob: _Problem, sd: np.ndarray) -> dict[int, np.ndarray]:
    """Each RMS drive's current at nodes 0 … K−1 along a profile γ̇ (A), friction exact."""
    v, k = prob.v, prob.L.k
    b = sd**2
    a = np.diff(b) / (2 * prob.delta)
    out = {}
    for ir, lim in enumerate(prob.rms):
        j = lim.index
        tc = v["m"][j][:k] * a + v["c"][j][:k] * b[:k] + v["g"][j][:k]
        for t in prob.terms[j]:
            tc = tc + t.value(b)[:k]
        out[ir] = tc / lim.drive.torque_per_amp
    return out


def convex_bound(
    dynamics: PathDynamics,
    grid: GridBound,
    tolerance: float = CUT_TOLERANCE,
    max_iterations: int = MAX_ITERATIONS,
    time_limit_s: float = TIME_LIMIT_S,
    guide: bool = True,
) -> ConvexBound:
    """The convex bound on the TOPP-RA bound's grid, by cutting planes (module docstring).

    Args:
        dynamics: The path dynamics.
        grid: The TOPP-RA bound on the same grid (planner.certify.toppra_bound.bound_on_grid):
            its grid, its refined chord domain X and its optimum (where the first cuts go).
        tolerance: Stop when the LP optimum changes by less than this, relative.
        max_iterations: Largest number of LP solves.
        time_limit_s: Stop after this wall time (s); the last optimum stands.
        guide: Place the first cuts at the convex optimum found by IPOPT (else along the
            TOPP-RA optimum and its slower copies; the bound is sound either way).

    Returns:
        The bound: the last LP optimum, a lower bound at every iteration.

    Raises:
        SolverError: If HiGHS does not solve an LP to optimality.
    """
    t0 = time.perf_counter()
    prob = _Problem(dynamics, grid)
    # The TOPP-RA optimum on the bound's grid (with the end stages' extra nodes): the start.
    sd0 = np.interp(prob.gamma, grid.gamma, np.sqrt(np.maximum(grid.R, 0.0)))
    cur0 = _profile_currents(prob, sd0)
    x0 = _start_point(prob, sd0, cur0)
    xg = _guide(prob, prob.rows.matrix(prob.L.size), x0) if guide else None
    if xg is None:
        prob.friction_tangents()
        prob.initial_cuts(sd0, cur0)
    else:
        prob.minimal_cuts()
        prob.add_cuts(xg, every=True)
    lp = _Highs(prob)
    history: list[float] = []
    converged = False
    x = np.zeros(prob.L.size)
    for _ in range(max(1, max_iterations)):
        out = lp.solve()
        if isinstance(out, str):
            # Only an optimum is a bound (a feasible point of the LP may lie above it).
            if not history:
                raise SolverError(f"convex bound: HiGHS ends with '{out}' on the first LP "
                                  "(numerical trouble; try another number of grid points)")
            log.warning("convex bound: HiGHS ends with '%s' after %d LPs; the last optimum "
                        "(%.6g s) stands", out, len(history), history[-1])
            break
        t_f, x = out
        history.append(t_f)
        log.debug("convex bound LP %d: %.9g s", len(history), t_f)
        added = prob.add_cuts(x)
        if added == 0:
            converged = True
            break
        if len(history) > 1 and abs(history[-1] - history[-2]) <= tolerance * abs(history[-1]):
            converged = True
            break
        if time.perf_counter() - t0 > time_limit_s:
            log.warning("convex bound: stopped at the time cap after %d LPs (%.6g s stands)",
                        len(history), t_f)
            break
        lp.add_pending()
    L = prob.L
    rms = {lim.name: float(np.sqrt(max(x[L.heat[ir]].sum(), 0.0) / max(x[L.T], 1e-300)))
           for ir, lim in enumerate(prob.rms)}
    return ConvexBound(
        t_f=max(history),
        gamma=prob.gamma,
        sd=np.sqrt(np.maximum(prob.X * x[L.beta], 0.0)),
        kept=prob.kept,
        iterations=len(history),
        history=history,
        converged=converged,
        solve_time_s=time.perf_counter() - t0,
        rms=rms,
    )
