"""The kernels the plants share (numba-compatible; jitted by :func:`cablehaptics._jit.maybe_jit`):
the physics pieces of a sub-step (:mod:`.substep`) and the device's control period in one call
(:mod:`.period`)."""
