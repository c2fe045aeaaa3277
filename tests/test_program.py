"""Issue 28: programs of moves and dwells, the cycle's RMS limit, the cycle's figures and files."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import (
    ROOT,
    pendulum_config,
    refused_without_output,
    scara_config,
    write_config,
)

import planner
from planner.cli import main
from planner.optimise.options import BSplineOptions
from planner.path.paths import make_path
from planner.program.spec import Dwell, PathMove, Program

SCARA_CYCLE = ROOT / "robots" / "scara_cycle.yaml"
# The moves planned alone are compared by t_f; the convex bound (their gap) is not tested here.
OPTIONS = planner.PlanOptions(simulate=False, rms_bound=False)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    values = np.array(rows[1:], dtype=float)
    return {name: values[:, k] for k, name in enumerate(rows[0])}


@pytest.fixture(scope="module")
def cycle_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """The shipped SCARA cycle from the command line, as the README runs it."""
    out = tmp_path_factory.mktemp("cycle") / "out"
    code = main([str(SCARA_CYCLE), "--out", str(out), "--quiet", "--rate", "1000"])
    assert code == 0
    return out, json.loads((out / "report.json").read_text())


def test_the_shipped_cycle_writes_one_set_over_the_whole_cycle(cycle_run):
    out, report = cycle_run
    assert {p.name for p in out.iterdir()} >= {"trajectory.csv", "report.json", "drives.png",
                                               "joints.png", "path.png"}
    cols = read_csv(out / "trajectory.csv")
    prog = report["program"]
    assert cols["t"][-1] == pytest.approx(prog["cycle_time_s"], abs=1e-12)
    assert report["csv_rows"] == cols["t"].size
    # One move index per row, in order, every step present.
    assert np.all(np.diff(cols["move"]) >= 0)
    assert set(cols["move"].astype(int)) == set(range(len(prog["steps"])))
    # Dwells are rows at rest.
    for step in prog["steps"]:
        rows = cols["move"] == step["move"]
        if step["kind"] == "dwell":
            for name in ("shoulder", "elbow"):
                assert np.abs(cols[f"qd_{name}"][rows]).max() == 0.0


def test_the_whole_cycle_is_simulated_with_its_state_carried_across(cycle_run):
    _out, report = cycle_run
    sim = report["simulation"]
    assert sim is not None, report["simulation_error"]
    # Open loop over the whole cycle, moves and dwells: the plan's voltages hold the arm on it.
    assert sim["max_joint_deviation_rad"] < 1e-6
    assert sim["max_tool_deviation_m"] < 1e-6


def test_each_step_of_the_cycle_simulation_starts_where_the_last_ended(tmp_path):
    program = {"repeat": True, "moves": [{"path": {"type": "joint", "to": [0.0, 0.5]}},
                                         {"dwell": 0.3},
                                         {"path": {"type": "joint", "to": [0.3, 0.6]}}]}
    result = planner.plan_program(planner.load_robot(pendulum_config(tmp_path, program)))
    steps = result.simulation.steps
    assert len(steps) == len(result.steps) == 3
    for before, after in itertools.pairwise(steps):
        assert np.array_equal(after.q[0], before.q[-1])
        assert np.array_equal(after.qd[0], before.qd[-1])
    # The dwell holds the pendulum against gravity: it stays put, driven by R I_hold alone.
    assert steps[1].max_joint_deviation < 1e-6


def test_a_cycle_exports_one_joint_trajectory_and_a_looping_page(tmp_path):
    program = {"repeat": True, "moves": [{"path": {"type": "joint", "to": [0.0, 0.5]}},
                                         {"dwell": 0.2},
                                         {"path": {"type": "joint", "to": [0.3, 0.6]}}]}
    config = pendulum_config(tmp_path, program)
    out, jt = tmp_path / "out", tmp_path / "cycle_jt.yaml"
    assert main([str(config), "--out", str(out), "--quiet", "--html", "--rate", "500",
                 "--hold-to-grid", "--joint-trajectory", str(jt)]) == 0
    msg = yaml.safe_load(jt.read_text())
    rows = read_csv(out / "trajectory.csv")
    assert len(msg["points"]) == rows["t"].size
    last = msg["points"][-1]["time_from_start"]
    assert last["sec"] + 1e-9 * last["nanosec"] == pytest.approx(rows["t"][-1], abs=1e-9)
    assert np.allclose(np.diff(rows["t"]), 1 / 500, atol=1e-12)  # held to the grid
    page = (out / "playback.html").read_text()
    cycle = json.loads((out / "report.json").read_text())["program"]["cycle_time_s"]
    assert f"t_f = {cycle:.4f} s" in page and "looping" in page


def test_the_cycle_closes(cycle_run):
    out, report = cycle_run
    cols = read_csv(out / "trajectory.csv")
    steps = report["program"]["steps"]
    assert np.allclose(steps[-1]["q_end"], steps[0]["q_start"], atol=1e-9)
    for name in ("shoulder", "elbow"):
        assert cols[f"q_{name}"][-1] == pytest.approx(cols[f"q_{name}"][0], abs=1e-8)


def test_energy_and_rms_match_a_direct_integration_of_the_csv(cycle_run):
    """The report's cycle figures (direct model) against the CSV's samples (tables)."""
    out, report = cycle_run
    cols = read_csv(out / "trajectory.csv")
    t = cols["t"]
    for drive in report["program"]["drives"]:
        name = drive["joint"]
        i, u = cols[f"current_{name}"], cols[f"voltage_{name}"]
        rms = np.sqrt(np.trapezoid(i**2, t) / t[-1])
        energy = np.trapezoid(np.maximum(u * i, 0.0), t)
        net = np.trapezoid(u * i, t)
        assert drive["rms_current_A"] == pytest.approx(rms, rel=2e-3)
        assert drive["energy_J"] == pytest.approx(energy, rel=5e-3)
        assert drive["net_energy_J"] == pytest.approx(net, rel=5e-3)
        assert drive["peak_current_A"] == pytest.approx(np.abs(i).max(), rel=1e-3)
        resistance = yaml.safe_load(SCARA_CYCLE.read_text())["joints"][name]["drive"]["resistance"]
        assert drive["copper_loss_J"] == pytest.approx(resistance * rms**2 * t[-1], rel=4e-3)


def _separate_plans(robot: planner.Robot, moves: list[dict[str, Any]]) -> list[planner.Plan]:
    """Each line or joint move planned on its own with planner.plan, from the previous end."""
    from planner import joint_paths

    q = robot.initial_configuration
    plans = []
    for cfg in moves:
        seeded = dataclasses.replace(robot, initial_configuration=q)
        if cfg["type"] == "joint":
            path = joint_paths.through(seeded, [q.tolist(), cfg["to"]])
        else:
            start = seeded.tool_position(q)
            path = make_path({"type": "line", "start": start.tolist(),
                              "end": [*cfg["to"], float(start[2])]})
        plans.append(planner.plan(seeded, path, OPTIONS))
        q = plans[-1].dynamics.joint_path.q[-1]
    return plans


def _without_rms(robot: planner.Robot) -> planner.Robot:
    joints = [j if j.drive is None else dataclasses.replace(
        j, drive=dataclasses.replace(j.drive, rms_current_limit=None)) for j in robot.joints]
    return dataclasses.replace(robot, joints=joints)


def test_without_a_binding_cycle_limit_the_cycle_is_its_moves_planned_alone(cycle_run):
    """The RMS limit is the cycle's: with it not binding, each move is timed by its pointwise
    limits alone, exactly as planned on its own without an RMS limit; planned on its own
    under the RMS limit (over that move alone), each is slower."""
    _, report = cycle_run
    prog = report["program"]
    assert not any(b.endswith("(cycle)") for b in prog["binding"])
    robot = planner.load_robot(SCARA_CYCLE)
    moves = [m["path"] for m in robot.config["program"]["moves"] if "path" in m]
    alone = _separate_plans(_without_rms(robot), moves)
    durations = [s["duration_s"] for s in prog["steps"] if s["kind"] != "dwell"]
    assert durations == pytest.approx([p.t_f for p in alone], rel=1e-9)
    dwells = sum(m["dwell"] for m in robot.config["program"]["moves"] if "dwell" in m)
    assert prog["cycle_time_s"] == pytest.approx(sum(p.t_f for p in alone) + dwells, rel=1e-9)
    assert prog["lower_bound_s"] <= prog["cycle_time_s"]
    each_rms_limited = _separate_plans(robot, moves)
    assert all(a.t_f >= d * (1 - 1e-9) for a, d in zip(each_rms_limited, durations, strict=True))
    assert sum(a.t_f for a in each_rms_limited) > sum(durations) * (1 + 1e-3)


def test_every_path_type_is_a_move_from_the_previous_end(tmp_path):
    program = {"repeat": True, "moves": [
        {"path": {"type": "line", "to": [0.30, 0.10]}},
        {"path": {"type": "arc", "center": [0.25, 0.10], "radius": 0.05, "start_angle": 0.0,
                  "end_angle": -1.5707963267948966}},
        {"dwell": 0.1},
        {"path": {"type": "waypoints", "points": [[0.25, 0.05], [0.20, 0.0], [0.15, 0.02],
                                                  [0.10, 0.05]]}},
        {"path": {"type": "joint", "to": [3.07, 2.41]}},
    ]}
    robot = planner.load_robot(_scara_program(tmp_path, program))
    # Continuity and verification, not optimality: a coarse timing does.
    quick = planner.PlanOptions(simulate=False, nodes=801,
                                bspline=BSplineOptions(control_points=10, max_control_points=20))
    result = planner.plan_program(robot, options=quick)
    assert [s.kind for s in result.steps] == ["line", "arc", "dwell", "waypoints", "joint"]
    moves = [s for s in result.steps if s.plan is not None]
    for before, after in itertools.pairwise(moves):
        assert np.abs(after.q_start - before.q_end).max() < 1e-6  # the IK branch carried over
        end = robot.tool_position(before.q_end)
        start = after.plan.sample_at(np.array([0.0])).ee[0]
        assert np.linalg.norm((start - end)[:2]) < 1e-6
    assert all(p.verification.ok for p in result.plans)


def _line_there_and_back(robot: planner.Robot, dwell: float) -> Program:
    p0 = robot.tool_position(robot.initial_configuration)
    moves: list[Any] = [PathMove({"type": "line", "to": (p0 + np.array([0.3, 0.0, 0.0])).tolist()})]
    moves += [Dwell(dwell)] if dwell else []
    moves.append(PathMove({"type": "line", "to": p0.tolist()}))
    moves += [Dwell(dwell)] if dwell else []
    return Program(moves, repeat=True)


@pytest.mark.slow
def test_the_cycle_rms_binds_where_each_move_alone_is_rms_limited():
    robot = planner.load_robot(ROOT / "robots" / "scara.yaml")
    program = _line_there_and_back(robot, 0.0)
    result = planner.plan_program(robot, program, OPTIONS)
    limit = 2.0  # A, the shoulder's rms_current_limit in scara.yaml
    for plan in result.plans:  # each move alone, under the drive's own RMS limit
        alone = planner.plan(dataclasses.replace(plan.robot, joints=robot.joints), plan.path,
                             OPTIONS)
        assert "rms_current[shoulder]" in alone.active_limits
    shoulder = next(d for d in result.drives if d.joint == "shoulder")
    assert shoulder.rms_current <= limit * (1 + 1e-6)
    assert shoulder.rms_current >= limit * (1 - 1e-3)
    assert "rms_current[shoulder] (cycle)" in result.binding
    # Independently of the figures: the moves' currents from their own samples.
    heat = 0.0
    for plan in result.plans:
        t = np.linspace(0.0, plan.t_f, 20001)
        heat += np.trapezoid(plan.sample_at(t, kinematics=False).current[:, 0] ** 2, t)
    assert np.sqrt(heat / result.t_f) == pytest.approx(shoulder.rms_current, rel=1e-4)


@pytest.mark.slow
def test_a_dwell_cools_the_cycle_so_its_moves_are_no_longer_slowed():
    robot = planner.load_robot(ROOT / "robots" / "scara.yaml")
    tight = planner.plan_program(robot, _line_there_and_back(robot, 0.0), OPTIONS)
    cooled = planner.plan_program(robot, _line_there_and_back(robot, 0.3), OPTIONS)
    # The SCARA's joints are vertical: at rest it holds no weight, a dwell draws no current.
    assert all(np.nanmax(np.abs(s.hold_current)) == 0.0 for s in cooled.steps if s.plan is None)
    assert cooled.moves_time < tight.moves_time * (1 - 0.01)
    shoulder = next(d for d in cooled.drives if d.joint == "shoulder")
    assert shoulder.rms_current <= 2.0 * (1 + 1e-6)


def test_a_dwells_holding_current_is_gravity_torque_over_n_km(tmp_path):
    program = {"repeat": True, "moves": [{"path": {"type": "joint", "to": [0.0, 0.5]}},
                                         {"dwell": 0.5},
                                         {"path": {"type": "joint", "to": [0.3, 0.6]}}]}
    robot = planner.load_robot(pendulum_config(tmp_path, program))
    result = planner.plan_program(robot, options=OPTIONS)
    dwell = result.steps[1]
    q1, q2 = dwell.q_start
    assert (q1, q2) == pytest.approx((0.0, 0.5), abs=1e-12)
    # Two 2 kg links of 0.25 m, centres at mid-link, swinging about y (z up): V = m g z.
    g = 9.81
    torque = -g * (0.75 * np.cos(q1) + 0.25 * np.cos(q1 + q2))  # N m, ∂V/∂q1
    assert dwell.hold_current[0] == pytest.approx(torque / (100 * 0.05), rel=1e-9)
    assert np.isnan(dwell.hold_current[1])  # no drive on the elbow
    # The dwell's heat is in the cycle's RMS.
    shoulder = result.drives[0]
    heat = sum(
        np.trapezoid(p.sample_at(t := np.linspace(0, p.t_f, 20001), kinematics=False)
                     .current[:, 0] ** 2, t) for p in result.plans)
    heat += dwell.hold_current[0] ** 2 * 0.5
    assert shoulder.rms_current == pytest.approx(np.sqrt(heat / result.t_f), rel=1e-4)


def test_a_dwell_before_the_first_move_holds_its_start(tmp_path):
    program = {"moves": [{"dwell": 0.3}, {"path": {"type": "joint", "points": [[0.1, 0.4],
                                                                             [0.0, 0.5]]}}]}
    result = planner.plan_program(planner.load_robot(pendulum_config(tmp_path, program)),
                                  options=OPTIONS)
    dwell, move = result.steps
    assert np.array_equal(dwell.q_start, move.q_start)
    assert dwell.q_start == pytest.approx([0.1, 0.4], abs=1e-12)
    q1, q2 = dwell.q_start
    torque = -9.81 * (0.75 * np.cos(q1) + 0.25 * np.cos(q1 + q2))  # N m, as above
    assert dwell.hold_current[0] == pytest.approx(torque / 5.0, rel=1e-9)
    rows = result.sample_at(np.linspace(0.0, 0.29, 5))
    assert np.allclose(rows.q, [0.1, 0.4], atol=1e-9)  # the samples hold the same pose
    assert np.allclose(rows.current[:, 0], dwell.hold_current[0], rtol=1e-6)


def test_dwells_that_alone_overheat_a_drive_are_an_error_naming_it(tmp_path):
    program = {"repeat": True, "moves": [{"path": {"type": "joint", "to": [0.0, 0.5]}},
                                         {"dwell": 5.0},
                                         {"path": {"type": "joint", "to": [0.3, 0.6]}}]}
    robot = planner.load_robot(pendulum_config(tmp_path, program, rms=1.0))  # holds about 1.9 A
    with pytest.raises(planner.InfeasibleError, match=r"rms_current\[shoulder\]: the dwells hold"):
        planner.plan_program(robot, options=OPTIONS)


def test_a_program_built_in_python_is_checked_as_the_yaml_is():
    with pytest.raises(planner.ConfigError, match="a number > 0"):
        Dwell(-1.0)
    with pytest.raises(planner.ConfigError, match="at least one path move"):
        Program([Dwell(0.2)])


def test_python_and_yaml_programs_plan_alike(tmp_path):
    program = {"moves": [{"path": {"type": "joint", "to": [0.0, 0.5]}}, {"dwell": 0.2}]}
    robot = planner.load_robot(pendulum_config(tmp_path, program))
    from_yaml = planner.plan_program(robot, options=OPTIONS)
    built = Program([PathMove({"type": "joint", "to": [0.0, 0.5]}), Dwell(0.2)])
    from_python = planner.plan_program(robot, built, OPTIONS)
    assert from_python.t_f == from_yaml.t_f
    assert from_yaml.t_f == pytest.approx(from_yaml.plans[0].t_f + 0.2, rel=1e-12)


def test_a_repeated_move_reuses_its_plan(tmp_path):
    there, back = {"type": "joint", "to": [0.0, 0.5]}, {"type": "joint", "to": [0.3, 0.6]}
    program = {"repeat": True, "moves": [{"path": there}, {"path": back}, {"path": there},
                                         {"path": back}]}
    result = planner.plan_program(planner.load_robot(pendulum_config(tmp_path, program)),
                                  options=OPTIONS)
    assert [s.reused_from for s in result.steps] == [None, None, 0, 1]
    assert result.steps[2].plan is result.steps[0].plan


# --- bad input: one line, exit 2, nothing written ---------------------------------------------


def _scara_program(tmp_path: Path, program: Any, path: bool = False) -> Path:
    cfg = scara_config()
    if not path:
        del cfg["path"]
    cfg["program"] = program
    return write_config(tmp_path, cfg)


LINE = {"path": {"type": "line", "to": [0.30, 0.10]}}


@pytest.mark.parametrize(("program", "path", "says"), [
    ({"moves": []}, False, "at least one path move"),
    ({"moves": [LINE, {"dwell": 0}]}, False, "dwell = 0"),
    ({"moves": [LINE, {"dwell": -1.0}]}, False, "a number > 0"),
    ({"moves": [LINE, {"dwell": "long"}]}, False, "dwell = 'long'"),
    ({"moves": [LINE, {"dwel": 0.3}]}, False, "did you mean 'dwell'"),
    ({"moves": [LINE], "repeat": True}, False, "does not close"),
    ({"moves": [{"path": {"type": "line", "to": [0.9, 0.9]}}]}, False, "program.moves[0]"),
    ({"moves": [LINE, {"path": {"type": "line", "start": [0.0, 0.3], "end": [0.1, 0.3]}}]},
     False, "starts 0."),
    ({"moves": [LINE]}, True, "both path: and program:"),
    ({"moves": [LINE], "cycle": True}, False, "unknown key 'cycle'"),
])
def test_a_bad_program_is_one_line_and_writes_nothing(tmp_path, capsys, program, path, says):
    config = _scara_program(tmp_path, program, path)
    assert says in refused_without_output(capsys, config, tmp_path / "out")


def test_the_shipped_cycles_are_valid_yaml_with_units():
    for name in ("scara_cycle.yaml", "ur5_cycle.yaml"):
        text = (ROOT / "robots" / name).read_text()
        cfg = yaml.safe_load(text)
        assert "program" in cfg and "path" not in cfg
        for line in text.splitlines():
            if line.strip().startswith(("- path:", "- dwell:")):
                assert "#" in line, f"{name}: no unit comment on {line.strip()}"
