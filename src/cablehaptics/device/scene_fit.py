"""Does a scene fit a device? Warnings for objects that the handle can never reach.

A scene is written in a device's base frame [m]. The paper's scenes are placed inside the paper
device's workspace; on another device (another frame, another size) an object may lie entirely
outside the region the handle can reach, and the run then renders free space without saying so.
:func:`scene_fit_warnings` minimises every object's gap function g (g < 0 inside the object)
over the controllable workspace, the convex hull of the effective anchors
(:meth:`~cablehaptics.kinematics.Mechanism.contains`), parametrised by barycentric weights,
from several starts: an object whose smallest g is positive is never touched. The objects are
convex (spheres, boxes, half-spaces), so g is convex and its largest value over the hull is at
a vertex: an object negative at every vertex fills the whole workspace.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .spec import DeviceSpec

__all__ = ["scene_fit_warnings"]


def scene_fit_warnings(scene: Any, spec: DeviceSpec, *, starts: int = 8) -> list[str]:
    """One sentence per object of ``scene`` that the device's handle can never touch.

    Args:
        scene: A :class:`~cablehaptics.environment.Scene`, base frame of ``spec``.
        spec: The device.
        starts: Starts of the minimisation (the centroid, then random weights, fixed seed).

    Returns:
        The warnings, empty if every object can be reached.
    """
    from scipy.optimize import minimize

    b = np.asarray(spec.mechanism.effective_anchors, dtype=float)
    m = len(b)
    rng = np.random.default_rng(0)
    x0s = [np.full(m, 1.0 / m), *rng.dirichlet(np.ones(m), size=max(starts - 1, 0))]
    name = getattr(spec, "name", "device")
    out = []
    for obj in scene.objects:

        def gap(w: np.ndarray, obj: Any = obj) -> float:
            p = (w / w.sum()) @ b
            return float(obj.contact_floats(float(p[0]), float(p[1]), float(p[2]))[0])

        lowest = math.inf
        for x0 in x0s:
            res = minimize(gap, x0, method="L-BFGS-B", bounds=[(1e-12, 1.0)] * m)
            lowest = min(lowest, float(res.fun), gap(x0))
            if lowest < 0.0:
                break
        at_vertices = [gap(np.eye(m)[i] + 1e-12) for i in range(m)]
        if lowest > 0.0:
            out.append(
                f"scene object {obj.name!r} lies outside the workspace of device {name!r} "
                f"(nearest reachable point {lowest:.3g} m away): the handle can never touch it; "
                "is the scene written in this device's frame?"
            )
        elif max(at_vertices) < 0.0:
            out.append(
                f"scene object {obj.name!r} contains the whole workspace of device {name!r}: "
                "the handle is always in contact"
            )
    return out
