"""The package's exceptions: one base class, one subclass per part of the pipeline.

Every message says what is wrong, where (file, joint, frame, γ or time) and how to fix it;
where a name was expected, it lists the valid names.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error this package raises on purpose.

    The message is complete on its own; the parts a caller may act on are also kept as data.
    A hint that names a planner option writes it ``PlanOptions.<field>`` and lists the field
    in ``options``, so that a front end can name its own flag instead (the CLI does).

    Args:
        message: What is wrong, where and how to fix it.
        where: Where, as data: e.g. ``{"joint": "elbow", "gamma": 1.2}`` (SI units).
        hint: How to fix it, if it is a separate clause of the message.
        options: The PlanOptions fields the message names.
    """

    def __init__(
        self,
        message: str = "",
        *,
        where: dict[str, object] | None = None,
        hint: str | None = None,
        options: tuple[str, ...] = (),
    ) -> None:
        super().__init__(message)
        self.where = dict(where or {})
        self.hint = hint
        self.options = tuple(options)


class ConfigError(PlannerError):
    """A YAML or command-line input is missing, malformed or out of range."""


class ModelError(PlannerError):
    """The URDF cannot be loaded or does not fit what the configuration asks of it."""


class PathError(PlannerError):
    """A Cartesian path is ill-defined."""


class KinematicsError(PlannerError):
    """Inverse kinematics along the path fails (unreachable, singular, limits, branch flip)."""


class InfeasibleError(PlannerError):
    """No timing can satisfy the limits (e.g. the path is infeasible even at rest)."""


class SolverError(PlannerError):
    """The optimiser did not converge, or its plan fails the dense-grid check."""

    def __init__(self, message: str, status: str = "", worst: str = "", **data: object) -> None:
        super().__init__(message, **data)  # type: ignore[arg-type]
        self.status = status
        self.worst = worst


def did_you_mean(name: str, valid: list[str]) -> str:
    """Return a short clause listing the valid choices for a misspelt name.

    Args:
        name: The name the user gave.
        valid: The names that would have been accepted.

    Returns:
        A string such as ``"valid: a, b, c"``.
    """
    import difflib

    close = difflib.get_close_matches(name, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"valid: {', '.join(valid) if valid else '(none)'}{hint}"
