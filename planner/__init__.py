"""planner: minimum-time path planning for serial robot arms with DC drives.

Pipeline: robot (URDF + YAML) → path r(γ) → joint path q(γ) → dynamics tables → timing γ(τ)
→ problem → solve → verify → export.
"""

from planner.errors import (
    ConfigError,
    InfeasibleError,
    KinematicsError,
    ModelError,
    PathError,
    PlannerError,
    SolverError,
)
from planner.result import Plan
from planner.robot import Robot, load_robot
from planner.solve import BSplineOptions, DensityOptions, PaperOptions, PlanOptions, plan

__all__ = [
    "BSplineOptions",
    "ConfigError",
    "DensityOptions",
    "InfeasibleError",
    "KinematicsError",
    "ModelError",
    "PaperOptions",
    "PathError",
    "Plan",
    "PlanOptions",
    "PlannerError",
    "Robot",
    "SolverError",
    "load_robot",
    "plan",
]
