"""A function call on its way in a forked process, while this one goes on with other work.

plan() has independent pieces of work that each keep one core busy, such as the verification
of a candidate and its simulation. :class:`ForkedCall` runs one of them in a forked child
(which sees every argument without pickling; only the result comes back) and collects it in
:meth:`ForkedCall.result`.

It forks only where that is safe and pays (:func:`can_fork`): the ``fork`` start method
exists, this process has no other Python thread (a lock another thread held at the fork would
stay held in the child), it is not itself a daemonic worker, and there is more than one CPU.
Otherwise, and whenever the child does not return a value (it failed to start, raised, or
died), the call runs here in :meth:`ForkedCall.result`: the same function on the same
arguments, so the same value or the same exception, with its traceback.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)


def can_fork() -> bool:
    """Whether a call may run in a forked process (see the module docstring)."""
    return ("fork" in multiprocessing.get_all_start_methods()
            and threading.active_count() == 1
            and not multiprocessing.current_process().daemon
            and (os.cpu_count() or 1) > 1)


#: Signals held back while forking, so that the child never runs the parent's handlers.
_HELD = {signal.SIGINT, signal.SIGTERM}


def _child(fn: Callable[..., Any], args: tuple[Any, ...], conn: Any, parent_end: Any) -> None:
    """In the forked process: call, and send ("ok", value) or ("failed", why) back."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)
    # The parent's end of the pipe, inherited: closed, so that a parent that goes away
    # breaks the pipe instead of leaving this process blocked on a full one.
    parent_end.close()
    try:
        message: tuple[str, Any] = ("ok", fn(*args))
    except Exception as exc:  # the parent calls again and raises it with its traceback
        message = ("failed", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(message)
    except Exception as exc:  # a value that does not pickle: the parent calls again
        conn.send(("failed", f"its value does not pickle ({type(exc).__name__}: {exc})"))
    conn.close()


class ForkedCall:
    """``fn(*args)`` running in a forked process if it can (see the module docstring).

    Args:
        fn: The function; its value must pickle.
        *args: Its arguments.
        fork: Whether to fork (default: :func:`can_fork`).
        name: The child's name, for logs.
    """

    def __init__(self, fn: Callable[..., Any], *args: Any, fork: bool | None = None,
                 name: str = "planner-worker") -> None:
        self.fn, self.args, self.name = fn, args, name
        self.forked = False
        self._proc: Any = None
        self._conn: Any = None
        if not (can_fork() if fork is None else fork):
            return
        ctx = multiprocessing.get_context("fork")
        receive, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child, args=(fn, args, send, receive), daemon=True,
                           name=name)
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            proc.start()
        except OSError as exc:
            log.warning("%s: the worker process failed to start (%s); running here", name, exc)
            receive.close()
        else:
            self._proc, self._conn, self.forked = proc, receive, True
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            send.close()

    def result(self) -> Any:
        """The value (waiting for the child), or the call made here if the child has none."""
        if self._proc is not None:
            try:
                kind, value = self._conn.recv()
            except (EOFError, OSError):
                kind, value = "died", "it ended without a result"
            finally:
                self.close()
            if kind == "ok":
                return value
            # A call that raised raises again here; a worker that died is worth a warning.
            log.log(logging.WARNING if kind == "died" else logging.INFO,
                    "%s: the worker process failed (%s); running here", self.name, value)
        return self.fn(*self.args)

    def close(self) -> None:
        """Stop the child, if it still runs (its value is dropped)."""
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join()
            self._conn.close()
            self._proc = self._conn = None
