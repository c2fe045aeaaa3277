"""Inverse kinematics along the path: the joint path q(γ) and its exact γ-derivatives.

q(γ) is found node by node on a dense γ grid by continuation: a Taylor predictor from the
previous node, then Newton steps with Pinocchio's frame Jacobian (damped least squares) until
the tool is on the path to well below 1e-9 m. The derivatives follow from the differential
relations of the task map t(q) (world-aligned, linear then angular rows)::

    J q'   = r'
    J q''  = r''  − a(q, q', 0)                       (a: classical frame acceleration)
    J q''' = r''' − d/dγ a(q, q', q'')|_(q''' = 0)     (from the world spatial acceleration)

solved exactly at each node. For a redundant arm the task is completed by the linear rows
C q = C q₀, C an orthonormal basis of the null space of J at the start: the extended-Jacobian
method, which holds the start's null-space coordinates fixed. It is smooth in γ (so q''' exists)
and costs no extra tuning; it fails only where the extended Jacobian is singular, which is
reported like any other singularity.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from planner.errors import KinematicsError
from planner.paths import Path, PathSample
from planner.robot import Robot

log = logging.getLogger(__name__)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
WORLD = pin.ReferenceFrame.WORLD


@dataclass
class IKOptions:
    """Options of the inverse kinematics along the path.

    Attributes:
        nodes: Number of γ nodes of the grid (>= 2000 recommended).
        tolerance: Newton stops when the task error is below this (m, rad).
        max_iterations: Newton iterations per node before the point is declared unreachable.
        singular_value_min: Smallest admissible singular value of the task Jacobian (m/rad).
        branch_jump: Largest admissible distance between predictor and solution (rad).
    """

    nodes: int = 2001
    tolerance: float = 1e-12
    max_iterations: int = 30
    singular_value_min: float = 1e-3
    branch_jump: float = 0.05


@dataclass
class JointPath:
    """The joint path on the γ grid.

    Attributes:
        gamma: γ nodes (N,).
        q: Joint positions (N, nq), rad or m.
        dq: q' = dq/dγ (N, nq).
        ddq: q'' (N, nq).
        dddq: q''' (N, nq).
        tool_dp: The tool's actual world linear velocity per unit γ, dp/dγ = J_lin q' (N, 3).
        tool_ddp: Its γ-derivative, d²p/dγ² (N, 3).
        sample: The Cartesian path sampled on the grid.
        residual: Largest tool error over the grid (m, or rad for orientation rows).
        sigma_min: Smallest singular value of the (extended) task Jacobian per node (N,).
        null_rows: The extension rows C for a redundant arm (k, nq), or None.
        options: The grid and the inverse kinematics' tolerances.
        given: The joint-space path (planner.joint_paths.JointSpacePath) when q(γ) was given
            rather than found by inverse kinematics; None for a tool path.
    """

    gamma: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dddq: np.ndarray
    tool_dp: np.ndarray
    tool_ddp: np.ndarray
    sample: PathSample
    residual: float
    sigma_min: np.ndarray
    null_rows: np.ndarray | None = None
    options: IKOptions = field(default_factory=IKOptions)
    given: Any = None


class TaskMap:
    """The task map of a robot: tool error, Jacobian and derivative drifts at a configuration."""

    def __init__(self, robot: Robot, q_start: np.ndarray) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fid = robot.tool_frame_id
        self.rows = robot.task_rows
        self.null_rows: np.ndarray | None = None
        if len(self.rows) < robot.nq:
            J = self.jacobian_rows(q_start)
            _, _, vt = np.linalg.svd(J)
            self.null_rows = vt[len(self.rows) :]
            self.null_ref = self.null_rows @ q_start

    @classmethod
    def for_joint_path(cls, robot: Robot, joint_path: JointPath) -> TaskMap:
        """The task map of a solved joint path: its null-space rows and their reference."""
        tm = cls(robot, robot.initial_configuration)
        tm.null_rows = joint_path.null_rows
        if tm.null_rows is not None:
            tm.null_ref = tm.null_rows @ joint_path.q[0]
        return tm

    def jacobian_rows(self, q: np.ndarray) -> np.ndarray:
        """The task rows of the world-aligned frame Jacobian (after kinematics at q)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = motion_matrix(pin.getFrameJacobian(self.model, self.data, self.fid, LWA), self.model.nv)
        return J[self.rows]

    def extended(self, J: np.ndarray) -> np.ndarray:
        """The task Jacobian with the null-space rows appended (square)."""
        return J if self.null_rows is None else np.vstack([J, self.null_rows])

    def error(self, q: np.ndarray, target_p: np.ndarray, target_R: np.ndarray | None) -> Any:
        """Task error (target − current) in the task rows, plus null-space rows."""
        M = self.data.oMf[self.fid]
        e6 = np.zeros(6)
        e6[:3] = target_p - M.translation
        if target_R is not None:
            e6[3:] = M.rotation @ pin.log3(M.rotation.T @ target_R)
        e = e6[self.rows]
        if self.null_rows is not None:
            e = np.concatenate([e, self.null_ref - self.null_rows @ q])
        return e

    def newton(
        self, q: np.ndarray, target_p: np.ndarray, target_R: np.ndarray | None, opts: IKOptions
    ) -> tuple[np.ndarray, float, np.ndarray]:
        """Newton/DLS iterations to put the tool on the target.

        Returns:
            The configuration, the final error norm, and the extended Jacobian there.
        """
        Jx = None
        err = np.inf
        for _ in range(opts.max_iterations):
            Jx = self.extended(self.jacobian_rows(q))
            e = self.error(q, target_p, target_R)
            err = float(np.max(np.abs(e)))
            if err < opts.tolerance:
                break
            # Damped least squares; the damping vanishes as the error does, so the converged
            # point is exact.
            lam = min(1e-6, err) ** 2
            dq = Jx.T @ np.linalg.solve(Jx @ Jx.T + lam * np.eye(Jx.shape[0]), e)
            step = np.max(np.abs(dq))
            if step > 0.2:
                dq *= 0.2 / step
            q = q + dq
        return q, err, Jx

    def derivatives(
        self, q: np.ndarray, Jx: np.ndarray, r1: np.ndarray, r2: np.ndarray, r3: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Solve the differential relations for q', q'', q''' at a node.

        Args:
            q: The configuration (on the path).
            Jx: The extended task Jacobian at q.
            r1: Task first derivative, 6-D [p'; ω] (world-aligned).
            r2: Second derivative [p''; ω'].
            r3: Third derivative [p'''; ω''].

        Returns:
            q', q'', q''', and the tool's world linear p' and p''.
        """
        model, data, fid, rows = self.model, self.data, self.fid, self.rows
        extra = 0 if self.null_rows is None else self.null_rows.shape[0]

        # One inverse for the three solves (Jx is square and checked well-conditioned).
        Jinv = np.linalg.inv(Jx)

        def solve(rhs6: np.ndarray) -> np.ndarray:
            rhs = rhs6[rows]
            if extra:
                rhs = np.concatenate([rhs, np.zeros(extra)])
            return Jinv @ rhs

        zero = np.zeros(model.nv)
        dq = solve(r1)
        # Classical acceleration drift a(q, q', 0) = J' q'.
        pin.forwardKinematics(model, data, q, dq, zero)
        drift2 = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
        ddq = solve(r2 - drift2)
        # Jerk drift: the tool's jerk with q''' = 0 (linear and angular rows).
        _, v_lin, acc_lin, drift3 = _frame_motion(model, data, fid, q, dq, ddq, zero)
        dddq = solve(r3 - drift3)
        return dq, ddq, dddq, v_lin, acc_lin


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A × b of two 3-vectors (np.cross's generality costs far more, per node here)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def motion_matrix(a: np.ndarray, nv: int) -> np.ndarray:
    """A 6 × nv matrix from Pinocchio (which returns a flat 6-vector when nv = 1)."""
    return np.asarray(a).reshape(6, nv)


def _frame_motion(
    model: pin.Model,
    data: pin.Data,
    fid: int,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    qddd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A frame origin's position, velocity, acceleration and 6-D jerk [j_p; α̇] (world).

    The world spatial acceleration (a_o, α) is the time derivative of the world spatial
    velocity, so its own derivative is ∂a/∂q q̇ + ∂a/∂v q̈ + ∂a/∂a q⃛ (Pinocchio's
    acceleration derivatives). For the point p, a_p = a_o + α × p + ω × v_p, hence
    j_p = ȧ_o + α̇ × p + 2 α × v_p + ω × a_p.
    """
    # The derivatives' pass also leaves the joints' placements, velocities and accelerations
    # at (q, q̇, q̈) in data, as forwardKinematics would.
    pin.computeForwardKinematicsDerivatives(model, data, q, qd, qdd)
    _, a_dq, a_dv, a_da = pin.getFrameAccelerationDerivatives(model, data, fid, WORLD)
    pin.updateFramePlacements(model, data)
    p = data.oMf[fid].translation.copy()
    v = pin.getFrameVelocity(model, data, fid, LWA).vector
    a = pin.getFrameAcceleration(model, data, fid, LWA).vector
    w, v_lin, alpha = v[3:], v[:3], a[3:]
    acc = a[:3] + _cross(w, v_lin)
    ds = np.reshape(a_dq, (6, -1)) @ qd + np.reshape(a_dv, (6, -1)) @ qdd
    if qddd.any():
        ds += np.reshape(a_da, (6, -1)) @ qddd
    jerk = ds[:3] + _cross(ds[3:], p) + _cross(alpha, 2.0 * v_lin) + _cross(w, acc)
    return p, v_lin, acc, np.concatenate([jerk, ds[3:]])


def tool_motion(
    model: pin.Model,
    data: pin.Data,
    fid: int,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    qddd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A frame origin's world position and its first three time derivatives from joint motion.

    Args:
        model: The Pinocchio model.
        data: Its data (overwritten).
        fid: The frame.
        q: Joint positions (rad or m).
        qd: Joint velocities.
        qdd: Joint accelerations.
        qddd: Joint jerks.

    Returns:
        Position (m), velocity (m/s), acceleration (m/s²) and jerk (m/s³) of the frame origin.
    """
    p, v, acc, jerk6 = _frame_motion(model, data, fid, q, qd, qdd, qddd)
    return p, v, acc, jerk6[:3]


def tool_motions(
    robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, qddd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`tool_motion` of the robot's tool frame at K instants.

    Args:
        robot: The robot.
        q: Joint positions (K, nq), rad or m.
        qd: Their time derivatives (K, nq); with γ in place of time, their γ-derivatives, and
            the results are then the tool's γ-derivatives.
        qdd: Second derivatives (K, nq).
        qddd: Third derivatives (K, nq).

    Returns:
        Position (m), velocity (m/s), acceleration (m/s²) and jerk (m/s³), each (K, 3).
    """
    model = robot.model
    data = model.createData()
    rows = [tool_motion(model, data, robot.tool_frame_id, q[k], qd[k], qdd[k], qddd[k])
            for k in range(q.shape[0])]
    return tuple(np.array([r[i] for r in rows]).reshape(-1, 3) for i in range(4))


def exact_configurations(
    robot: Robot, joint_path: JointPath, sample: PathSample, q_guess: np.ndarray
) -> np.ndarray:
    """Configurations that put the tool exactly on the path at sampled points.

    Newton from a close guess (the interpolated joint path), with the joint path's
    null-space rows for a redundant arm, so that the result is the joint path's own branch.

    Args:
        robot: The robot.
        joint_path: The joint path (for its null-space rows and tolerances).
        sample: The path at the points (γ, p, rotation).
        q_guess: Guesses (K, nq), rad or m.

    Returns:
        The configurations (K, nq).

    Raises:
        KinematicsError: If Newton does not reach the path (1e-10 m or rad) at a point.
    """
    tm = TaskMap.for_joint_path(robot, joint_path)
    out = np.empty_like(np.asarray(q_guess, dtype=float))
    for k in range(out.shape[0]):
        R_target = sample.rotation[k] if robot.is_pose_task else None
        out[k], err, _ = tm.newton(q_guess[k], sample.p[k], R_target, joint_path.options)
        if err > 1e-10:
            raise KinematicsError(
                f"inverse kinematics misses the path by {err:.3g} m (or rad) at "
                f"γ = {sample.gamma[k]:.6g}: the joint-path grid is too coarse there; "
                "increase PlanOptions.nodes",
                where={"gamma": float(sample.gamma[k])}, options=("nodes",),
            )
    return out


def _reachable_without_null_rows(
    robot: Robot, q: np.ndarray, target_p: np.ndarray, target_R: np.ndarray | None,
    opts: IKOptions,
) -> bool:
    """Whether the task rows alone (no null-space rows) reach the target from q.

    The same damped Newton as the path's, on the task rows only (a wide Jacobian), with
    three times the iterations: it may have further to go.
    """
    free = TaskMap(robot, q)
    free.null_rows = None
    longer = dataclasses.replace(opts, max_iterations=3 * opts.max_iterations)
    _, err, _ = free.newton(q, target_p, target_R, longer)
    return err <= 1e-10


def _where(gamma: float, p: np.ndarray, unit: str) -> str:
    return f"at γ = {gamma:.6g} {unit}, point ({', '.join(f'{x:.4f}' for x in p)}) m"


def _check_orientation_task(robot: Robot, sample: PathSample) -> None:
    """Raise KinematicsError if the path's orientation and the task do not fit together."""
    if not robot.is_pose_task and sample.rotation is not None:
        raise KinematicsError(
            f"the path sets an orientation but the task is {'+'.join(robot.task)} (position "
            "only), so it would be ignored: use 'task: pose' or drop the path's orientation"
        )
    if robot.is_pose_task and sample.rotation is None:
        raise KinematicsError(
            "task 'pose' needs an orientation on the path: add 'orientation: fixed' or a list "
            "of quaternions under path:"
        )


def _check_node(
    robot: Robot, tm: TaskMap, opts: IKOptions, k: int, gamma: float, point: np.ndarray,
    R_target: np.ndarray | None, pred: np.ndarray, qk: np.ndarray, err: float, Jx: np.ndarray,
    unit: str,
) -> float:
    """Check one IK node: reached, on its branch, away from singularities, within range.

    Args:
        robot: The robot.
        tm: The task map (its null rows, for the redundancy message).
        opts: The IK options.
        k: The node's index.
        gamma: Its γ.
        point: The path point there (m).
        R_target: The path's orientation there, for a pose task.
        pred: The configuration predicted from the previous node (rad or m).
        qk: Newton's solution.
        err: Its task error (m, or rad).
        Jx: The task Jacobian (with the null rows) at qk.
        unit: The path's unit of γ.

    Returns:
        The smallest singular value of Jx.

    Raises:
        KinematicsError: Naming the point, γ and what failed.
    """
    where = _where(gamma, point, unit)
    if err > 1e-10:
        if tm.null_rows is not None and _reachable_without_null_rows(
                robot, pred, point, R_target, opts):
            raise KinematicsError(
                f"path point {where} is reachable, but not with the redundancy resolution: "
                f"the {'+'.join(robot.task)} task leaves {tm.null_rows.shape[0]} joint "
                "direction(s) free, which the planner holds at their start values "
                "(extended Jacobian), and this point needs them to move; follow more task "
                "components (e.g. task: [x, y]) or change initial_configuration",
                where={"gamma": float(gamma)},
            )
        raise KinematicsError(
            f"path point unreachable {where}: inverse kinematics stops {err:.3g} m (or rad) "
            "away; move the path inside the workspace or change initial_configuration",
            where={"gamma": float(gamma)},
        )
    jump = float(np.max(np.abs(qk - pred)))
    if k > 0 and jump > opts.branch_jump:
        raise KinematicsError(
            f"inverse kinematics jumped branch {where}: the solution moved {jump:.3g} rad "
            f"(or m) from its prediction; refine the grid (PlanOptions.nodes > "
            f"{opts.nodes}) or keep the path away from singular configurations",
            where={"gamma": float(gamma)}, options=("nodes",),
        )
    sigma = float(np.linalg.svd(Jx, compute_uv=False)[-1])
    if sigma < opts.singular_value_min:
        raise KinematicsError(
            f"path passes through a singularity {where}: the task Jacobian's smallest "
            f"singular value is {sigma:.3g} (< {opts.singular_value_min:g}); keep the "
            "path away from the workspace boundary and aligned axes",
            where={"gamma": float(gamma)},
        )
    for j in robot.joints:
        if not j.lower - 1e-12 <= qk[j.index] <= j.upper + 1e-12:
            raise KinematicsError(
                f"path leaves joint '{j.name}' range {where}: q = {qk[j.index]:.6g} {j.unit}, "
                f"range [{j.lower:.6g}, {j.upper:.6g}] {j.unit}; move the path or pick another "
                "branch with initial_configuration",
                where={"gamma": float(gamma), "joint": j.name},
            )
    return sigma


def solve_joint_path(robot: Robot, path: Path, options: IKOptions | None = None) -> JointPath:
    """Follow the path with inverse kinematics by continuation from the initial configuration.

    Args:
        robot: The robot.
        path: The tool path (world frame).
        options: Grid size and tolerances.

    Returns:
        The joint path with q', q'', q''' on the grid.

    Raises:
        KinematicsError: If a point is unreachable, the path passes through (or too near) a
            singularity, leaves a joint's position range, or the solution jumps branch.
    """
    opts = options or IKOptions()
    if opts.nodes < 3:
        raise KinematicsError(
            f"IK grid of {opts.nodes} nodes: need at least 3; raise PlanOptions.nodes "
            "(default 2001)", options=("nodes",),
        )
    gamma = np.linspace(0.0, path.gamma_end, opts.nodes)
    sample = path.sample(gamma)
    _check_orientation_task(robot, sample)
    tm = TaskMap(robot, robot.initial_configuration)
    n, nq = gamma.size, robot.nq
    q = np.empty((n, nq))
    dq, ddq, dddq = np.empty_like(q), np.empty_like(q), np.empty_like(q)
    tool_dp, tool_ddp = np.empty((n, 3)), np.empty((n, 3))
    sig = np.empty(n)
    r1, r2, r3 = sample.motion(1), sample.motion(2), sample.motion(3)
    residual = 0.0
    qk = robot.initial_configuration.copy()
    h = gamma[1] - gamma[0]
    for k in range(n):
        R_target = sample.rotation[k] if robot.is_pose_task else None
        if k > 0:
            qk = q[k - 1] + dq[k - 1] * h + ddq[k - 1] * h**2 / 2 + dddq[k - 1] * h**3 / 6
        pred = qk.copy()
        qk, err, Jx = tm.newton(qk, sample.p[k], R_target, opts)
        sig[k] = _check_node(robot, tm, opts, k, gamma[k], sample.p[k], R_target, pred, qk, err,
                             Jx, path.unit)
        residual = max(residual, err)
        q[k] = qk
        dq[k], ddq[k], dddq[k], tool_dp[k], tool_ddp[k] = tm.derivatives(
            qk, Jx, r1[k], r2[k], r3[k]
        )
    log.info(
        "joint path: %d nodes, residual %.2e, min singular value %.3g", n, residual, sig.min()
    )
    return JointPath(
        gamma=gamma,
        q=q,
        dq=dq,
        ddq=ddq,
        dddq=dddq,
        tool_dp=tool_dp,
        tool_ddp=tool_ddp,
        sample=sample,
        residual=residual,
        sigma_min=sig,
        null_rows=tm.null_rows,
        options=opts,
    )
