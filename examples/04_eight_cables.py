"""Beyond the paper: an 8-cable, cube-frame device (m = 8), designed, checked and self-calibrated
with the same code as the paper's 4-cable one.

Run: python examples/04_eight_cables.py
"""

import itertools

import numpy as np

import cablehaptics as ch

# Anchors at the corners of a 2 m cube, base frame [m]; attachments at the corners of a 10 cm
# cube around the handle, platform frame [m], each facing its anchor.
corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
anchors = 2.0 * corners
attachments = 0.05 * (2.0 * corners - 1.0)
mech = ch.Mechanism(anchors, attachments)
center = np.array([1.0, 1.0, 1.0])
spec = ch.DeviceSpec(mechanism=mech, initial_lengths=mech.cable_lengths(center), name="cube-8")
print(f"{spec.n_cables} cables; condition number of J at the centre: "
      f"{mech.condition_number(center):.3f} (1 is isotropic)")

# With m - 3 = 5 redundant cables, tensions can pull against each other: the distribution
# below is the one closest to mid-range that produces 20 N along +y plus the weight [N].
force = np.array([0.0, 20.0, (spec.platform.mass + spec.sensor.handle_mass) * 9.81])
dist = ch.distribute_tensions(mech, center + 0.3, force, min_tension=5.0,
                              max_tension=spec.max_tension)
print("tensions [N]:", np.round(dist.tensions, 1), "feasible:", dist.feasible)

# Self-calibration (eq. 7: n >= (4m - 6)/(m - 3) poses) in a gauge of our choosing: anchor 0
# at the origin, anchor 2 = (0, 2, 0) on +y, anchor 1 = (0, 0, 2) in the plane x = 0 (z > 0),
# which is the frame the anchors were written in, so the errors compare directly.
n_min = ch.minimum_poses(spec.n_cables)
data = ch.synthesize(spec, 30, seed=3, noise_std=0.1e-3, max_tilt=0.0)
result = ch.calibrate(data.measurements, data.attachments, visits=data.visits,
                      gauge=ch.Gauge(origin=0, axis=2, plane=1), noise_std=0.1e-3)
err = np.abs(result.anchors - data.anchors).max()
print(f"poses needed: {n_min}; used: {result.n_poses}; converged: {result.converged}; "
      f"largest anchor error {err * 1e3:.2f} mm (largest std "
      f"{result.anchor_std.max() * 1e3:.2f} mm)")
