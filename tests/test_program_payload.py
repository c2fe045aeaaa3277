"""Issue 31, item 4: what the arm carries changes along a program (``pick:`` and ``place:``).

Oracles: a move carrying a part against the same move planned alone by the single-path
planner with the part as the robot YAML's ``payload:``, and against the same move empty; a
dwell's holding current, the moves' torques and the simulated dwell's current against
pin.rnea on a model whose tool body the test loads itself with pin.Inertia (not through
planner.model.payload), with N K_m and N² J_m from the drive's numbers; the cycle's RMS
against the moves' sampled currents integrated and the dwells' I_hold² t.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, pendulum_config, refused_without_output, write_config

import planner
from planner.cli.program_summary import program_summary
from planner.optimise.options import BSplineOptions
from planner.output.program_report import program_dict
from planner.path.paths import make_path

SCARA_CYCLE = ROOT / "robots" / "scara_cycle.yaml"
UR5_CYCLE = ROOT / "robots" / "ur5_cycle.yaml"
#: The quick options of the other plan tests (tables on 801 nodes, a short refinement).
QUICK = planner.PlanOptions(nodes=801, simulate=False,
                            bspline=BSplineOptions(control_points=12, max_control_points=20))
#: A part the SCARA's pen tip picks up: 1 kg more than doubles the elbow's inertia about its
#: axis (0.3 m out), so its current limit is reached sooner.
SCARA_PART = {"mass": 1.0, "center_of_mass": [0.0, 0.0, -0.02]}  # kg, m in pen_tip's frame
#: A part the UR5's flange picks up: kg, m and kg m² in tool0's frame.
UR5_PART = {"mass": 3.0, "center_of_mass": [0.02, -0.01, 0.05],
            "inertia": {"ixx": 0.004, "iyy": 0.005, "izz": 0.006}}
#: A drive on the UR5's shoulder lift (the joint gravity loads most): N, ohm, H, N m/A,
#: V s/rad, kg m², V, A.
LIFT_DRIVE = {"gear_ratio": 100, "resistance": 0.5, "inductance": 0.0, "torque_constant": 0.1,
              "back_emf_constant": 0.1, "rotor_inertia": 1e-5, "voltage_limit": 48.0,
              "current_limit": 10.0}


# --- the SCARA: a move carrying a part is timed with it --------------------------------------


def _scara_cfg() -> dict[str, Any]:
    """The shipped SCARA cycle, its URDF path absolute, without the drives' RMS limits: the
    cycle's RMS would couple the moves' timings, and here each move is to be timed by its own
    limits alone, as when planned on its own."""
    cfg = yaml.safe_load(SCARA_CYCLE.read_text())
    cfg["urdf"] = str(ROOT / "robots" / "scara.urdf")
    for joint in cfg["joints"].values():
        del joint["drive"]["rms_current_limit"]
    return cfg


def _scara_line(robot: planner.Robot, q: np.ndarray, to: list[float]) -> planner.Plan:
    """A line move from q (rad) to ``to`` (m, in the start's plane), planned on its own."""
    seeded = dataclasses.replace(robot, initial_configuration=q)
    start = seeded.tool_position(q)
    path = make_path({"type": "line", "start": start.tolist(), "end": [*to, float(start[2])]})
    return planner.plan(seeded, path, QUICK)


@pytest.fixture(scope="module")
def scara_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The cycle with the part picked up at the grip dwell's end and put down at the release
    dwell's end, so that the transfer (move 2) carries it; and its moves planned alone."""
    folder = tmp_path_factory.mktemp("scara_payload")
    cfg = _scara_cfg()
    moves = cfg["program"]["moves"]
    approach, transfer = moves[0]["path"]["to"], moves[2]["path"]["to"]
    cfg["program"]["payloads"] = {"part": copy.deepcopy(SCARA_PART)}
    moves[1]["pick"] = "part"
    moves[3]["place"] = "part"
    result = planner.plan_program(planner.load_robot(write_config(folder, cfg)), options=QUICK)

    plain = _scara_cfg()
    del plain["program"]
    empty = planner.load_robot(write_config(folder, plain, "empty.yaml"))
    loaded = planner.load_robot(write_config(folder, {**plain, "payload": SCARA_PART},
                                             "loaded.yaml"))
    first = _scara_line(empty, empty.initial_configuration, approach)
    q1 = first.dynamics.joint_path.q[-1]
    return {"result": result, "approach": first,
            "transfer_loaded": _scara_line(loaded, q1, transfer),
            "transfer_empty": _scara_line(empty, q1, transfer), "folder": folder}


def test_each_step_carries_what_was_picked_before_it_and_not_put_down(scara_run):
    steps = scara_run["result"].steps
    assert [s.kind for s in steps] == ["line", "dwell", "line", "dwell", "line", "joint"]
    # A pick or place takes effect at its step's end: the grip dwell holds nothing yet, the
    # release dwell still holds the part.
    assert [s.carrying for s in steps] == [(), (), ("part",), ("part",), (), ()]
    assert steps[2].plan.robot.payload.mass == SCARA_PART["mass"]
    assert steps[0].plan.robot.payload is None and steps[4].plan.robot.payload is None


def test_the_move_carrying_the_part_is_the_move_planned_alone_with_it(scara_run):
    result = scara_run["result"]
    loaded, empty = scara_run["transfer_loaded"], scara_run["transfer_empty"]
    # The limits that bind empty involve the dynamics (a drive's current), so the part's
    # inertia must slow the move.
    assert any(n.startswith("current[") for n in empty.active_limits), empty.active_limits
    assert loaded.t_f > empty.t_f * 1.01
    assert result.steps[2].duration == pytest.approx(loaded.t_f, rel=1e-9)
    assert result.steps[2].plan.verification.ok
    # The empty moves are timed as without any payload.
    assert result.steps[0].duration == pytest.approx(scara_run["approach"].t_f, rel=1e-9)


def test_the_summary_and_report_say_what_each_step_carried(scara_run):
    result, folder = scara_run["result"], scara_run["folder"]
    text = program_summary(result, [folder / "report.json"], 1000.0, 1,
                           {"plan": 1.0, "outputs": 1.0, "total": 2.0})
    lines = {int(line.split("]")[0].split("[")[1]): line for line in text.splitlines()
             if line.startswith("  [")}
    assert "carrying nothing, then picks up part;" in lines[1]
    assert "carrying part (1 kg);" in lines[2]
    assert "carrying part (1 kg), then puts down part;" in lines[3]
    assert "carrying nothing;" in lines[4]
    report = program_dict(result)["program"]
    assert report["payloads"]["part"]["mass"] == SCARA_PART["mass"]
    steps = report["steps"]
    assert [s["carrying"] for s in steps] == [[], [], ["part"], ["part"], [], []]
    assert [(s["pick"], s["place"]) for s in steps] == [
        (None, None), ("part", None), (None, None), (None, "part"), (None, None), (None, None)]
    assert steps[2]["plan"]["model"]["payload"]["mass"] == SCARA_PART["mass"]
    assert steps[0]["plan"]["model"]["payload"] is None


# --- the UR5: a dwell holds the part against gravity ------------------------------------------


def _hand_models(urdf: Path, armature: np.ndarray) -> tuple[pin.Model, pin.Model]:
    """The UR5 empty and with UR5_PART on tool0's body, built here from the URDF."""
    empty = pin.buildModelFromUrdf(str(urdf))
    empty.armature[:] = armature
    loaded = pin.Model(empty)
    frame = loaded.frames[loaded.getFrameId("tool0")]
    i = UR5_PART["inertia"]
    part = pin.Inertia(UR5_PART["mass"], np.array(UR5_PART["center_of_mass"]),
                       np.diag([i["ixx"], i["iyy"], i["izz"]]))
    loaded.inertias[frame.parentJoint] = loaded.inertias[frame.parentJoint] + \
        frame.placement.act(part)
    return empty, loaded


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The shipped UR5 cycle, its shoulder lift driven, the part picked up at the approach's
    end (both dwells hold it, the transfer carries it) and put down at the second dwell's end;
    simulated."""
    cfg = yaml.safe_load(UR5_CYCLE.read_text())
    cfg["joints"]["shoulder_lift_joint"]["drive"] = dict(LIFT_DRIVE)
    cfg["program"]["payloads"] = {"part": copy.deepcopy(UR5_PART)}
    cfg["program"]["moves"][0]["pick"] = "part"
    cfg["program"]["moves"][3]["place"] = "part"
    robot = planner.load_robot(write_config(tmp_path_factory.mktemp("ur5_payload"), cfg))
    result = planner.plan_program(robot, options=dataclasses.replace(QUICK, simulate=True))
    armature = np.zeros(robot.nq)
    armature[1] = LIFT_DRIVE["gear_ratio"] ** 2 * LIFT_DRIVE["rotor_inertia"]  # N² J_m, kg m²
    empty, loaded = _hand_models(robot.urdf_path, armature)
    return {"result": result, "empty": empty, "loaded": loaded}


LIFT = 1  # shoulder_lift_joint's index in q
N_KM = LIFT_DRIVE["gear_ratio"] * LIFT_DRIVE["torque_constant"]  # N m/A


def _gravity(model: pin.Model, q: np.ndarray) -> np.ndarray:
    zero = np.zeros(model.nv)
    return pin.rnea(model, model.createData(), np.asarray(q), zero, zero)


def test_a_dwell_holds_the_arm_and_its_part_against_gravity(ur5_run):
    result, empty, loaded = ur5_run["result"], ur5_run["empty"], ur5_run["loaded"]
    dwells = [s for s in result.steps if s.plan is None]
    assert [s.carrying for s in result.steps] == [(), ("part",), ("part",), ("part",), ()]
    for dwell in dwells:
        held = _gravity(loaded, dwell.q_start)[LIFT] / N_KM
        assert dwell.hold_current[LIFT] == pytest.approx(held, rel=1e-9)
        # The part's weight is a current the empty arm would not draw.
        assert abs(held - _gravity(empty, dwell.q_start)[LIFT] / N_KM) > 0.5
        # The CSV's rows in the dwell carry the same current.
        rows = result.sample_at(np.linspace(dwell.t_start, dwell.t_end, 5)[1:-1])
        assert np.allclose(rows.current[:, LIFT], held, rtol=1e-12, atol=0)


def test_each_move_is_timed_with_the_dynamics_of_what_it_carries(ur5_run):
    result, empty, loaded = ur5_run["result"], ur5_run["empty"], ur5_run["loaded"]
    for step in (s for s in result.steps if s.plan is not None):
        model = loaded if step.carrying else empty
        other = empty if step.carrying else loaded
        t = np.linspace(0.0, step.plan.t_f, 9)
        traj = step.plan.sample_at(t)
        # The UR5's URDF gives no friction: the drive torque is the rigid-body torque.
        assert all(j.friction.coulomb == j.friction.viscous == 0.0 for j in result.robot.joints)

        def rnea(m: pin.Model, traj: Any = traj) -> np.ndarray:
            data = m.createData()
            return np.array([pin.rnea(m, data, traj.q[k], traj.qd[k], traj.qdd[k])
                             for k in range(traj.t.size)])

        assert np.abs(traj.torque - rnea(model)).max() < 1e-6
        assert np.abs(traj.torque - rnea(other)).max() > 1.0  # N m: the check tells them apart


def test_the_cycle_simulation_holds_the_part_with_the_model_that_carries_it(ur5_run):
    result, loaded = ur5_run["result"], ur5_run["loaded"]
    sim = result.simulation
    assert sim is not None, result.simulation_error
    assert sim.max_joint_deviation < 1e-6
    # The first dwell follows a move that carried nothing: simulated with the part, driven by
    # the part's holding voltage R I_hold, its current is the part's holding current.
    dwell = result.steps[1]
    held = _gravity(loaded, dwell.q_start)[LIFT] / N_KM
    assert np.allclose(sim.steps[1].current[:, LIFT], held, rtol=1e-6)


def test_the_dwells_heat_with_the_part_is_in_the_cycles_rms(ur5_run):
    result, loaded = ur5_run["result"], ur5_run["loaded"]
    heat = 0.0
    for step in result.steps:
        if step.plan is None:
            heat += (_gravity(loaded, step.q_start)[LIFT] / N_KM) ** 2 * step.duration
        else:
            t = np.linspace(0.0, step.plan.t_f, 20001)
            i = step.plan.sample_at(t, kinematics=False).current[:, LIFT]
            heat += np.trapezoid(i**2, t)
    lift = result.drives[LIFT]
    assert lift.joint == "shoulder_lift_joint"
    assert lift.rms_current == pytest.approx(np.sqrt(heat / result.t_f), rel=1e-4)


# --- a plan is reused only by a move carrying the same -----------------------------------------


def test_a_repeated_move_carrying_something_else_has_its_own_plan(tmp_path):
    there, back = {"type": "joint", "to": [0.0, 0.5]}, {"type": "joint", "to": [0.3, 0.6]}
    program = {"repeat": True, "payloads": {"part": {"mass": 0.5}}, "moves": [
        {"path": there}, {"path": back, "pick": "part"}, {"path": there},
        {"path": back, "place": "part"}]}
    result = planner.plan_program(planner.load_robot(pendulum_config(tmp_path, program, rms=None)),
                                  options=QUICK)
    assert [s.carrying for s in result.steps] == [(), (), ("part",), ("part",)]
    assert [s.reused_from for s in result.steps] == [None, None, None, None]
    assert result.steps[2].plan is not result.steps[0].plan
    assert result.steps[2].plan.robot.payload.mass == 0.5


# --- bad input: one line naming the move or payload and its key, exit 2, nothing written -------


def _bad(program: dict[str, Any]) -> dict[str, Any]:
    cfg = yaml.safe_load(SCARA_CYCLE.read_text())
    cfg["urdf"] = str(ROOT / "robots" / "scara.urdf")
    moves = cfg["program"]["moves"]
    for i, extra in program.pop("moves", {}).items():  # keys added to move i, or a new move
        moves[i:i + 1] = [{**moves[i], **extra}] if i < len(moves) else [extra]
    cfg["program"].update(program)
    return cfg


PART = {"part": {"mass": 1.0}}


@pytest.mark.parametrize(("program", "says"), [
    ({"payloads": PART, "moves": {1: {"pick": "box"}}},
     "program.moves[1].pick = 'box': not a payload of program.payloads"),
    ({"payloads": PART, "moves": {1: {"pick": "prat"}}}, "did you mean 'part'"),
    ({"moves": {1: {"pick": "part"}}}, "program.payloads declares none"),
    ({"payloads": {"part": {"mass": -1.0}}}, "program.payloads.part.mass = -1 must be >= 0"),
    ({"payloads": {"part": {"mass": 1.0, "inertia": {"ixx": -0.1}}}},
     "program.payloads.part.inertia is not positive semi-definite"),
    ({"payloads": {"part": {"mass": 1.0, "center_of_mass": [0, 0]}}},
     "program.payloads.part.center_of_mass has 2 entries"),
    ({"payloads": {"part": {"mass": 1.0, "colour": "red"}}},
     "program.payloads.part: unknown key 'colour'"),
    ({"payloads": {"part": 2.0}}, "program.payloads.part = 2.0: give a mapping"),
    ({"payloads": [1.0]}, "program.payloads = [1.0]"),
    ({"payloads": PART, "moves": {1: {"place": "part"}}},
     "program.moves[1].place = 'part': the arm does not hold it"),
    ({"payloads": PART, "moves": {1: {"pick": "part"}, 3: {"pick": "part"}}},
     "program.moves[3].pick = 'part': the arm already holds it (picked at program.moves[1])"),
    ({"payloads": PART, "moves": {1: {"pick": "part"}}},
     "the cycle ends holding 'part' (picked at program.moves[1])"),
    ({"payloads": PART, "moves": {1: {"pick": "part", "place": "part"}}},
     "program.moves[1]: place: and pick: both name 'part'"),
    ({"payloads": PART, "moves": {6: {"pick": "part"}}},
     "program.moves[6] has neither path: nor dwell:"),
    ({"payloads": PART, "moves": {1: {"pik": "part"}}}, "did you mean 'pick'"),
])
def test_a_bad_payload_or_event_is_one_line_and_writes_nothing(tmp_path, capsys, program, says):
    config = write_config(tmp_path, _bad(copy.deepcopy(program)))
    assert says in refused_without_output(capsys, config, tmp_path / "out")


# --- the same program from Python, and the shipped example ------------------------------------


def test_a_program_built_in_python_carries_as_the_yaml_says():
    from planner.program.spec import read_program

    line, home = {"type": "line", "to": [0.30, 0.10]}, {"type": "joint", "to": [3.07, 2.41]}
    built = planner.Program(
        [planner.PathMove(line), planner.Dwell(0.25, pick="part"), planner.PathMove(home),
         planner.Dwell(0.25, place="part")], repeat=True,
        payloads={"part": planner.Payload(1.0, center_of_mass=np.array([0.0, 0.0, -0.02]))})
    read = read_program({"repeat": True, "payloads": {"part": SCARA_PART}, "moves": [
        {"path": line}, {"dwell": 0.25, "pick": "part"}, {"path": home},
        {"dwell": 0.25, "place": "part"}]})
    assert built.carrying() == read.carrying() == [(), (), ("part",), ("part",)]
    assert read.payloads["part"].mass == built.payloads["part"].mass == 1.0
    assert np.array_equal(read.payloads["part"].center_of_mass, [0.0, 0.0, -0.02])
    with pytest.raises(planner.ConfigError, match=r"program.moves\[1\].place = 'part'"):
        planner.Program([planner.PathMove(line), planner.Dwell(0.25, place="part")],
                        payloads=built.payloads)


def test_the_shipped_pick_and_place_example_reads_with_units():
    from planner.program.spec import read_program

    text = (ROOT / "robots" / "ur5_pick_place.yaml").read_text()
    program = read_program(yaml.safe_load(text)["program"])
    assert program.repeat and program.payloads["part"].mass == 3.0
    assert program.carrying() == [(), ("part",), ("part",), ("part",), ()]
    for line in text.splitlines():
        if line.strip().startswith(("- path:", "- dwell:", "pick:", "place:", "mass:",
                                    "center_of_mass:", "inertia:")):
            assert "#" in line, f"no unit comment on {line.strip()}"
