"""Self-calibration from encoders alone (Section III) on synthetic data with known truth.

Run: python examples/02_self_calibration.py
"""

import numpy as np

import cablehaptics as ch

true_device = ch.paper_device()
# 40 poses spread over the workspace, 0.2 mm of length noise, encoder quantisation and cable
# stretch; no platform tilt here, so the model is exact up to the noise.
data = ch.synthesize(true_device, 40, seed=1, noise_std=0.2e-3, max_tilt=0.0)
print(f"identifiability bound (eq. 7) for m = 4: n >= {ch.minimum_poses(4)} poses")

# Step 1 (visits to the anchors) then step 2 (sparse least squares with the analytic H),
# in the paper's gauge: a_2 at the origin, a_1 on +y, a_4 in the plane x = 0.
result = ch.calibrate(data.measurements, data.attachments, visits=data.visits,
                      noise_std=0.2e-3)
error = result.anchors - data.anchors  # [m], base frame
print(f"converged: {result.converged}, RMS residual {result.rms_residual * 1e3:.3f} mm, "
      f"condition number of H {result.condition_number:.3g}")
print("anchor error [mm]:\n", np.round(error * 1e3, 2))
print("anchor std   [mm]:\n", np.round(result.anchor_std * 1e3, 2))
print("initial-length error [mm]:", np.round((result.initial_lengths - data.initial_lengths)
                                             * 1e3, 2))

# The calibrated device, ready for the controller (or `result.to_json()` for a file).
calibrated = result.device(true_device)
print("calibrated home position [m]:", np.round(calibrated.home_position(), 4))
