"""Kinematics of the paper's device: lengths, Jacobian, forward kinematics, tensions, workspace.

Run: python examples/01_kinematics.py
"""

import numpy as np

import cablehaptics as ch

dev = ch.paper_device()
mech = dev.mechanism
p = dev.home_position()  # platform position at encoder initialisation, base frame [m]
print("home position p [m]:", np.round(p, 4))

rho = mech.cable_lengths(p)  # eq. (1): cable lengths [m]
J = mech.jacobian(p)  # eq. (4): rho_dot = J p_dot, rows are unit cable vectors
print("cable lengths rho [m]:", np.round(rho, 4), " (Table II:", dev.initial_lengths, ")")
print("condition number of J:", round(mech.condition_number(p), 3))

# Forward kinematics closes the loop: noisy encoder lengths -> least-squares position [m].
rng = np.random.default_rng(0)
noisy = rho + rng.normal(0.0, 20e-6, size=rho.shape)  # 20 um of length noise [m]
fk = mech.solve_forward_kinematics(noisy, guess=p)
print(f"FK error {np.linalg.norm(fk.position - p) * 1e6:.1f} um, RMS residual "
      f"{fk.residual * 1e6:.1f} um, {fk.iterations} Gauss-Newton iterations")

# Tensions that make the cables apply 10 N along +x and hold the platform's weight [N].
weight = (dev.platform.mass + dev.sensor.handle_mass) * 9.81
force = np.array([10.0, 0.0, weight])
dist = ch.distribute_tensions(mech, p, force, min_tension=dev.actuator.min_tension,
                              max_tension=dev.max_tension)
print("tensions t [N]:", np.round(dist.tensions, 2), "feasible:", dist.feasible)
print("force check W t [N]:", np.round(mech.structure_matrix(p) @ dist.tensions, 6))

# Where can the device hold its platform against any 10 N force? (0.1 m grid)
forces = ch.ForceBall.holding(dev.platform.mass + dev.sensor.handle_mass, radius=10.0)
summary = ch.workspace_summary(mech, forces, min_tension=dev.actuator.min_tension,
                               max_tension=dev.max_tension, resolution=0.1)
print(f"wrench-feasible volume {summary.feasible_volume:.3f} m^3 of {summary.hull_volume:.3f}, "
      f"largest force in every direction at the centre {summary.max_force_center:.1f} N")
