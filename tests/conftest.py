"""Shared fixtures and independent reference formulas for the model, path and dynamics tests.

Everything numeric here is written from paper-notes.md (the SCARA's explicit M(q), Coriolis
term and Eq. 32-2), from the YAML/URDF files read directly, or is a generic finite-difference
stencil, so that the tests never compare the package against itself.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from planner.model.robot import Robot, load_robot
from planner.optimise.timing import BSplineTiming
from planner.path.dynamics import PathDynamics, build_path_dynamics
from planner.path.kinematics import IKOptions, JointPath, solve_joint_path
from planner.path.paths import Path as ToolPath
from planner.path.paths import make_path
from planner.pipeline import default_path
from planner.result import Plan

ROOT = Path(__file__).resolve().parents[1]
SCARA_URDF = ROOT / "robots" / "scara.urdf"
SCARA_YAML = ROOT / "robots" / "scara.yaml"
DATA = Path(__file__).resolve().parent / "data"
UR5_YAML = DATA / "ur5.yaml"

#: Link lengths of the paper's SCARA (Table 2), m.
L1, L2 = 0.21, 0.30
#: Grid sizes of the joint paths the fixtures build.
SCARA_NODES = 2001
UR5_NODES = 801
#: Newton's stopping tolerance on the task error (IKOptions default), m.
IK_TOL = 1e-12

#: 6th-order central first-derivative stencil, offsets -3..3 (error h^6 f^(7)/140).
FD6 = np.array([-1 / 60, 3 / 20, -3 / 4, 0.0, 3 / 4, -3 / 20, 1 / 60])
FD6_OFFSETS = np.arange(-3, 4)
FD6_ABS_SUM = float(np.abs(FD6).sum())  # 1.8333: amplification of noise by the stencil


# --- the paper's SCARA, written out from paper-notes §4 ------------------------------------


def paper_mass_matrix(q: np.ndarray) -> np.ndarray:
    """M(q) of Eq. 32-1 as reconstructed in paper-notes §4 (kg m²), without rotor inertia."""
    c, s = np.cos(q[1]), np.sin(q[1])
    m12 = 0.08 + 0.136 * c + 0.011 * s
    return np.array([[3.78 + 0.272 * c + 0.022 * s, m12], [m12, 0.08]])


def paper_coriolis(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C(q, q̇) q̇ from the Christoffel symbols: [h(2 q̇1 q̇2 + q̇2²), −h q̇1²] (N m)."""
    h = 0.011 * np.cos(q[1]) - 0.136 * np.sin(q[1])
    return np.array([h * (2 * qd[0] * qd[1] + qd[1] ** 2), -h * qd[0] ** 2])


def scara_fk(q: np.ndarray) -> np.ndarray:
    """Pen tip (x, y) in the world (m): Eq. 32-2 in the base frame, the base yawed by 180°.

    Accepts q of shape (2,) or (N, 2).
    """
    q = np.asarray(q, dtype=float)
    q1, q2 = q[..., 0], q[..., 1]
    xb = L1 * np.cos(q1) + L2 * np.cos(q1 + q2)
    yb = L1 * np.sin(q1) + L2 * np.sin(q1 + q2)
    return -np.stack([xb, yb], axis=-1)


def scara_jacobian(q: np.ndarray) -> np.ndarray:
    """World d(x, y)/dq of :func:`scara_fk` (m/rad), 2x2."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return -np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def scara_ik(x: float, y: float, elbow: float = 1.0) -> np.ndarray:
    """Closed-form IK of :func:`scara_fk`: elbow = +1 gives q2 > 0; q1 wrapped to [0, 2π)."""
    xb, yb = -x, -y
    c2 = (xb * xb + yb * yb - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = elbow * np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(yb, xb) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return np.array([np.mod(q1, 2 * np.pi), q2])


# --- finite differences ---------------------------------------------------------------------


def fd_grid(values: np.ndarray, h: float) -> np.ndarray:
    """6th-order central first derivative of samples on a uniform grid (axis 0).

    Returns the derivative at the interior samples 3 .. N-4 (N - 6 rows).
    """
    n = values.shape[0]
    out = np.zeros((n - 6, *values.shape[1:]))
    for c, o in zip(FD6, FD6_OFFSETS, strict=True):
        out += c * values[3 + o : n - 3 + o]
    return out / h


def fd_func(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """6th-order central first derivative of f at each x (f maps an array of x to rows)."""
    return sum(c * f(x + o * h) for c, o in zip(FD6, FD6_OFFSETS, strict=True)) / h


def ik_noise_tolerance(jp: JointPath) -> float:
    """Relative tolerance of a finite-difference check of q^(k) from q^(k-1) on the IK grid.

    The IK stops when the task error is below IK_TOL, so each q node carries noise up to
    δ = IK_TOL / σ_min (σ_min: smallest singular value of the task Jacobian along the path).
    The stencil turns noise δ into ≤ Σ|c| δ / h, and its truncation error h^6 |q^(7)| / 140 is
    below 1e-15 for every grid used here (h ≤ 2e-3). Each further derivative is computed
    exactly from the noisy q, so it carries the same relative noise; a safety factor of 10
    covers that propagation. The result (≈ 1e-7 for the SCARA, ≈ 2e-7 for the UR5) is applied
    relative to max |q^(k)| over the path.
    """
    h = float(jp.gamma[1] - jp.gamma[0])
    delta = IK_TOL / float(jp.sigma_min.min())
    return 10 * FD6_ABS_SUM * delta / h


#: Keys every report.json holds (planner.output.export.report_dict).
REPORT_KEYS = [
    "t_f",
    "method",
    "status",
    "iterations",
    "build_time_s",
    "solve_time_s",
    "limits",
    "verification",
    "lower_bound",
    "gap",
    "path",
    "history",
    "model",
    "csv_units",
]


# --- plans made by hand ---------------------------------------------------------------------


def hand_plan(robot: Robot, dyn: PathDynamics, t_f: float) -> Plan:
    """The smoothstep initial guess of a 12-point B-spline timing, stretched to t_f (s): a
    plan no optimiser made, for tests of what consumes plans."""
    timing = BSplineTiming(dyn.gamma_end, 12)
    return Plan(
        method="bspline",
        t_f=t_f,
        timing=timing,
        params=timing.initial_guess(),
        robot=robot,
        path=default_path(robot),
        dynamics=dyn,
        status="test",
        iterations=0,
        build_time_s=0,
        solve_time_s=0,
        samples=0,
    )


# --- configuration files ----------------------------------------------------------------------


def scara_config() -> dict[str, Any]:
    """The SCARA YAML as a fresh mapping, its URDF path made absolute (for tmp copies)."""
    cfg = yaml.safe_load(SCARA_YAML.read_text())
    cfg["urdf"] = str(SCARA_URDF)
    return copy.deepcopy(cfg)


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The CLI's stderr, which must be one ``error:`` line of at most MAX_MESSAGE, no traceback."""
    from planner.cli.command import MAX_MESSAGE

    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err and len(lines[0]) <= MAX_MESSAGE
    return lines[0]


def refused_without_output(capsys: pytest.CaptureFixture[str], config: Path, out: Path) -> str:
    """The CLI on ``config`` into ``out`` (quiet, no figures) refused: exit 2, one error line
    (:func:`error_line`), and no ``out`` folder left behind. Returns the line."""
    from planner.cli import main

    assert main([str(config), "--out", str(out), "--quiet", "--no-plots"]) == 2
    line = error_line(capsys)
    assert not out.exists()
    return line


def write_config(directory: Path, cfg: dict[str, Any], name: str = "robot.yaml") -> Path:
    """Dump a configuration mapping to a YAML file and return its path."""
    path = directory / name
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def pendulum_config(tmp_path: Path, program: Any, rms: float | None = 2.5) -> Path:
    """A YAML of tests/data/bound_pendulum.urdf with a drive on the shoulder and ``program``.

    Args:
        tmp_path: Where to write it.
        program: Its ``program`` mapping.
        rms: The shoulder's RMS current limit (A), or None for none.
    """
    drive = {"gear_ratio": 100, "resistance": 1.0, "inductance": 0.0,
             "torque_constant": 0.05, "back_emf_constant": 0.05, "rotor_inertia": 1e-6,
             "voltage_limit": 48.0, "current_limit": 3.0}
    if rms is not None:
        drive["rms_current_limit"] = rms
    cfg = {
        "urdf": str(DATA / "bound_pendulum.urdf"), "tool_frame": "tip", "task": ["x", "z"],
        "initial_configuration": [0.3, 0.6],
        "joints": {"shoulder": {"velocity_limit": 2.0, "drive": drive},
                   "elbow": {"velocity_limit": 2.0}},
        "program": program,
    }
    return write_config(tmp_path, cfg)


# --- fixtures ---------------------------------------------------------------------------------


@pytest.fixture(scope="session", autouse=True)
def _compiled_cache(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Compiled functions go to a folder of this session's, not the user's cache."""
    from planner.numerics import codegen

    mp = pytest.MonkeyPatch()
    mp.setenv(codegen.ENV_CACHE, str(tmp_path_factory.mktemp("compiled")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def scara_yaml() -> dict[str, Any]:
    """The raw SCARA YAML (read with PyYAML, independently of planner.model.config)."""
    return yaml.safe_load(SCARA_YAML.read_text())


@pytest.fixture(scope="session")
def scara() -> Robot:
    return load_robot(SCARA_YAML)


@pytest.fixture(scope="session")
def scara_path(scara: Robot) -> ToolPath:
    return make_path(scara.path_config)


@pytest.fixture(scope="session")
def scara_jp(scara: Robot, scara_path: ToolPath) -> JointPath:
    return solve_joint_path(scara, scara_path, IKOptions(nodes=SCARA_NODES))


@pytest.fixture(scope="session")
def scara_dyn(scara: Robot, scara_jp: JointPath) -> PathDynamics:
    return build_path_dynamics(scara, scara_jp)


@pytest.fixture(scope="session")
def ur5() -> Robot:
    return load_robot(UR5_YAML)


@pytest.fixture(scope="session")
def ur5_line_path(ur5: Robot) -> ToolPath:
    return make_path(ur5.path_config)


@pytest.fixture(scope="session")
def ur5_arc_path(ur5: Robot) -> ToolPath:
    """A horizontal arc of radius 0.15 m starting 0.06 mm from tool0 at the initial q."""
    start = np.array([0.5655, 0.2893, 0.2899])
    cfg = {
        "type": "arc",
        "center": (start - [0.15, 0.0, 0.0]).tolist(),
        "radius": 0.15,
        "start_angle": 0.0,
        "end_angle": 1.5,
        "normal": [0.0, 0.0, 1.0],
    }
    return make_path(cfg)


@pytest.fixture(scope="session")
def ur5_line_jp(ur5: Robot, ur5_line_path: ToolPath) -> JointPath:
    return solve_joint_path(ur5, ur5_line_path, IKOptions(nodes=UR5_NODES))


@pytest.fixture(scope="session")
def ur5_arc_jp(ur5: Robot, ur5_arc_path: ToolPath) -> JointPath:
    return solve_joint_path(ur5, ur5_arc_path, IKOptions(nodes=UR5_NODES))


@pytest.fixture(scope="session")
def ur5_line_dyn(ur5: Robot, ur5_line_jp: JointPath) -> PathDynamics:
    return build_path_dynamics(ur5, ur5_line_jp)


@pytest.fixture(scope="session")
def ur5_arc_dyn(ur5: Robot, ur5_arc_jp: JointPath) -> PathDynamics:
    return build_path_dynamics(ur5, ur5_arc_jp)


def ruckig_duration(d: float, v: float, a: float, j: float) -> float:
    """Ruckig's time-optimal 1-DoF rest-to-rest duration over d (the reference), s."""
    import ruckig

    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.current_velocity, inp.current_acceleration = [0.0], [0.0]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, traj) in (ruckig.Result.Working, ruckig.Result.Finished)
    return float(traj.duration)


def rail_robot(directory: Path, d: float, v: float, a: float | None, j: float | None) -> Robot:
    """The slider moving d metres along x under |q̇| <= v, |q̈| <= a, |q⃛| <= j (None: none).

    tests/data/slider.urdf with its rail lengthened to ±1 km, for the long moves.
    """
    urdf = directory / "rail.urdf"
    text = (DATA / "slider.urdf").read_text()
    urdf.write_text(text.replace('lower="-1" upper="2"', 'lower="-1000" upper="1000"'))
    cfg = {
        "urdf": str(urdf),
        "tool_frame": "tool",
        "task": ["x"],
        "initial_configuration": [0.0],
        "joints": {"rail": {"velocity_limit": v, "acceleration_limit": a, "jerk_limit": j}},
        "path": {"type": "line", "start": [0.0, 0.0, 0.0], "end": [d, 0.0, 0.0]},
    }
    return load_robot(write_config(directory, cfg, f"rail_{d}_{v}_{a}_{j}.yaml"))
