"""Kinematics of point-positioning cable mechanisms (Section II): lengths, J, forward kinematics."""

from .mechanism import ForwardKinematicsResult, Mechanism

__all__ = ["ForwardKinematicsResult", "Mechanism"]
