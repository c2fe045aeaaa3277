"""planner.simulation_job: the simulation in a forked process beside the verification.

The oracle is the same simulation run in this process: the forked one must give the same
result to the last bit, and every way the child can fail must end in the in-process result
or the simulation's own error.
"""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest
from conftest import hand_plan

from planner import simulation_job
from planner.dynamics import PathDynamics
from planner.errors import SolverError
from planner.robot import Robot
from planner.simulate import simulate
from planner.solve import PlanOptions, plan

needs_fork = pytest.mark.skipif(not simulation_job.can_fork(), reason="cannot fork here")


@pytest.fixture(scope="module")
def slow_plan(scara: Robot, scara_dyn: PathDynamics):
    return hand_plan(scara, scara_dyn, 8.3)


@needs_fork
def test_the_forked_simulation_is_the_in_process_one(slow_plan) -> None:
    job = simulation_job.start_simulation(slow_plan)
    assert job.forked
    forked = job.result()
    here = simulate(slow_plan)
    for name in ("t", "q", "qd", "current", "tool"):
        np.testing.assert_array_equal(getattr(forked, name), getattr(here, name))
    assert (forked.method, forked.nfev) == (here.method, here.nfev)


def test_without_fork_it_simulates_here(slow_plan) -> None:
    job = simulation_job.start_simulation(slow_plan, fork=False)
    assert not job.forked
    np.testing.assert_array_equal(job.result().q, simulate(slow_plan).q)


@needs_fork
def test_closing_stops_the_child(slow_plan) -> None:
    job = simulation_job.start_simulation(slow_plan)
    proc = job._proc
    job.close()
    assert not proc.is_alive()
    job.close()  # twice is harmless


@needs_fork
def test_a_child_that_dies_is_simulated_again_here(
    slow_plan, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    parent = os.getpid()

    def dies_in_the_child(p):
        if os.getpid() != parent:
            os._exit(3)
        return simulate(p)

    monkeypatch.setattr(simulation_job, "simulate", dies_in_the_child)
    res = simulation_job.start_simulation(slow_plan).result()
    assert "simulating here" in caplog.text
    np.testing.assert_array_equal(res.q, simulate(slow_plan).q)


@needs_fork
def test_the_childs_error_is_the_simulations_error(
    slow_plan, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fails(p):
        raise SolverError("simulation: CVODES failed (test)")

    monkeypatch.setattr(simulation_job, "simulate", fails)
    with pytest.raises(SolverError, match=r"CVODES failed \(test\)"):
        simulation_job.start_simulation(slow_plan).result()


def test_no_fork_beside_another_thread() -> None:
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert not simulation_job.can_fork()
    finally:
        stop.set()
        worker.join()


@needs_fork
def test_plan_attaches_the_forked_simulation(scara: Robot, scara_path, scara_dyn) -> None:
    p = plan(scara, scara_path, PlanOptions(), dynamics=scara_dyn)
    assert p.simulation is not None and p.simulation_error is None
    np.testing.assert_array_equal(p.simulation.q, simulate(p).q)
