"""Kinematics of point-positioning cable mechanisms (Section II): lengths, J, forward kinematics,
tension distribution and the wrench-feasible workspace."""

from .force_set import STANDARD_GRAVITY, ForceBall, ForcePolytope, ForceSet
from .mechanism import ForwardKinematicsResult, Mechanism
from .tension import TensionDistribution, distribute_tensions, solve_tension_distribution
from .workspace import (
    WorkspaceMap,
    WorkspaceSummary,
    condition_number_map,
    is_wrench_feasible,
    renderable_force_radius,
    workspace_grid,
    workspace_map,
    workspace_summary,
    wrench_feasibility_margin,
)

__all__ = [
    "STANDARD_GRAVITY",
    "ForceBall",
    "ForcePolytope",
    "ForceSet",
    "ForwardKinematicsResult",
    "Mechanism",
    "TensionDistribution",
    "WorkspaceMap",
    "WorkspaceSummary",
    "condition_number_map",
    "distribute_tensions",
    "is_wrench_feasible",
    "renderable_force_radius",
    "solve_tension_distribution",
    "workspace_grid",
    "workspace_map",
    "workspace_summary",
    "wrench_feasibility_margin",
]
