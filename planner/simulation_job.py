"""The simulation of a plan on its way, in a forked process, while this one verifies the plan.

plan() verifies its candidate independently before returning it, and simulates it after.
Both need only the candidate, so the simulation starts in a forked process as soon as the
candidate exists (:func:`start_simulation`), and its result is collected once the candidate
is verified (:meth:`SimulationJob.result`); a candidate that fails verification has its
simulation stopped (:meth:`SimulationJob.close`). The child sees the plan without pickling
it; only the SimulationResult comes back.

It forks only where that is safe and pays: the ``fork`` start method exists, this process has
no other Python thread (a lock another thread held at the fork would stay held in the child),
it is not itself a daemonic worker, and there is more than one CPU. Otherwise, or if the child
fails to start or dies, the simulation runs here, in :meth:`SimulationJob.result`: the same
function on the same plan, so the same result.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import traceback
from typing import Any

from planner.errors import PlannerError, SolverError
from planner.result import Plan
from planner.simulate import SimulationResult, ready_to_simulate, simulate

log = logging.getLogger(__name__)


def can_fork() -> bool:
    """Whether a simulation may run in a forked process (see the module docstring)."""
    return ("fork" in multiprocessing.get_all_start_methods()
            and threading.active_count() == 1
            and not multiprocessing.current_process().daemon
            and (os.cpu_count() or 1) > 1)


def _child(plan: Plan, conn: Any) -> None:
    """In the forked process: simulate, and send the outcome back.

    ("ok", result), ("error", message) for the simulation's own failure, or ("crash",
    traceback) for anything else (the parent then simulates again itself).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        message: tuple[str, Any] = ("ok", simulate(plan))
    except PlannerError as exc:
        message = ("error", str(exc))
    except Exception:
        message = ("crash", traceback.format_exc(limit=3))
    conn.send(message)
    conn.close()


class SimulationJob:
    """One plan's simulation, running in a forked process if it can (see the module docstring).

    Args:
        plan: The plan.
        fork: Whether to fork (default: :func:`can_fork`).
    """

    def __init__(self, plan: Plan, fork: bool | None = None) -> None:
        self.plan = plan
        self.forked = False
        self._proc: Any = None
        self._conn: Any = None
        if not (can_fork() if fork is None else fork):
            return
        # The child must find what the simulation compiles finished, not interpret it.
        ready_to_simulate(plan.robot)
        ctx = multiprocessing.get_context("fork")
        receive, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child, args=(plan, send), daemon=True,
                           name="planner-simulation")
        try:
            proc.start()
        except OSError as exc:
            log.warning("simulation: the worker process failed to start (%s); simulating here",
                        exc)
            receive.close()
        else:
            self._proc, self._conn, self.forked = proc, receive, True
        finally:
            send.close()

    def result(self) -> SimulationResult:
        """The simulation (waiting for the child), simulated here if there is none.

        Raises:
            SolverError: If the simulation fails (its message as simulate() gives it).
        """
        if self._proc is not None:
            try:
                kind, value = self._conn.recv()
            except (EOFError, OSError):
                kind, value = "lost", "the worker process ended without a result"
            finally:
                self.close()
            if kind == "ok":
                return value
            if kind == "error":
                raise SolverError(value)
            log.warning("simulation: the worker process failed (%s); simulating here",
                        value.strip().splitlines()[-1])
        return simulate(self.plan)

    def close(self) -> None:
        """Stop the child, if it still runs (its result is dropped)."""
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join()
            self._conn.close()
            self._proc = self._conn = None


def start_simulation(plan: Plan, fork: bool | None = None) -> SimulationJob:
    """Start simulating a plan (planner.simulate.simulate at its defaults); see SimulationJob."""
    return SimulationJob(plan, fork)
