"""Planners: terrain map -> altitude reference. Importing this package registers them all."""

from companion.planner import cubic, envelope, gaussian, linear, mpc_path, none, qp  # noqa: F401  (registration)
from companion.planner.base import PLANNERS, Planner, PlannerContext

__all__ = ["PLANNERS", "Planner", "PlannerContext"]
