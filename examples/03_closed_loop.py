"""A custom virtual scene rendered in closed loop on the simulated device, with a safety
supervisor and a crash-safe log, through the same runtime loop that drives hardware.

Run: python examples/03_closed_loop.py [OUT_DIR]
"""

import sys

import numpy as np

import cablehaptics as ch

out_dir = sys.argv[1] if len(sys.argv) > 1 else "runs/example-closed-loop"
spec = ch.paper_device()
home = spec.home_position()  # base frame [m]

# A floor 5 cm under the handle and a ball beside it (toward -x, away from the slanted
# workspace face A1-A2-A3 that lies close to the home pose); K_c [N/m], c_w [N s/m].
scene = ch.Scene(
    [
        ch.Plane(home + np.array([0, 0, -0.05]), (0, 0, 1), stiffness=2e4, damping=100.0,
                 name="floor"),
        ch.Sphere(home + np.array([-0.15, 0, 0]), 0.05, stiffness=2e4, damping=100.0,
                  name="ball"),
    ],
    mass=0.5,  # virtual mass m_p [kg]
    damping=4.0,  # free-space damping c [N s/m]
    name="floor-and-ball",
)

# A human hand (arm impedance) that moves down onto the floor, then sideways into the ball:
# waypoints (time [s], position [m]) relative to where the handle starts.
hand = ch.HandModel.following(
    [(0.0, (0, 0, 0)), (0.6, (0, 0, -0.06)), (1.4, (-0.12, 0, -0.04)), (2.0, (0.0, 0, 0.0))],
    relative=True,
)
device = ch.SimulatedDevice(spec, plant="lumped", hand=hand, seed=0)
controller = ch.AdmittanceController(device.spec, scene)  # the device's own spec and lengths
controller.reset(device.spec.home_position())
supervisor = ch.SafetySupervisor(device.spec)

result = ch.run_loop(device, controller, duration=2.0, supervisor=supervisor, log=out_dir)
print(result.summary() if hasattr(result, "summary") else result)

log = ch.load_log(out_dir)  # named columns, one call
z = log["p_z"] - (home[2] - 0.05)
print(f"{len(log['t'])} steps; deepest point below the floor {max(0.0, -z.min()) * 1e3:.2f} mm; "
      f"least cable tension {np.min([log[f'tension_{i}'] for i in range(1, 5)]):.1f} N")
