"""Kinematics of point-positioning cable mechanisms (Section II): lengths, J, forward kinematics,
tension distribution and the wrench-feasible workspace."""

from .force_set import STANDARD_GRAVITY, ForceBall, ForcePolytope, ForceSet
from .mechanism import ForwardKinematicsResult, Mechanism
from .stiffness import (
    directional_stiffness,
    holding_tensions,
    series_stiffness,
    structure_stiffness,
)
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
    "directional_stiffness",
    "distribute_tensions",
    "holding_tensions",
    "is_wrench_feasible",
    "renderable_force_radius",
    "series_stiffness",
    "solve_tension_distribution",
    "structure_stiffness",
    "workspace_grid",
    "workspace_map",
    "workspace_summary",
    "wrench_feasibility_margin",
]
