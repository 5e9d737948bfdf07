"""The lumped plant: a point-mass platform on m unilateral elastic cables driven by m reels.

State (base frame): the platform point P's position p [m] and velocity p_dot [m/s], and each reel's
angle theta_i [rad] (0 at the start pose, increasing when paying out) and rate theta_dot_i
[rad/s]. The platform and handle move as one point mass m_p + m_h (``platform.mass`` +
``sensor.handle_mass``), plus the hand's mass when an impedance hand grips the handle. Real gravity
(-z, 9.81 m/s^2, optional) acts on the platform and handle only.

Per physics step dt = control_dt / substeps (default 1e-4 s: 10 sub-steps in a 1 kHz period):

1. cable tensions t_i from the cable model (:mod:`.cable`), with free length
   L_i = L_i0 + radius theta_i;
2. platform: M p_ddot = sum_i (-t_i u_i) + f_gravity + f_hand_spring (W t of the contract);
3. reels: I theta_ddot_i = radius (t_i + t_el,i^2 / (2 EA)) - tau_i - b theta_dot_i - Coulomb,
   friction implicit (:mod:`.reel`);
4. **symplectic (semi-implicit) Euler**: velocities first, then positions with the new
   velocities. It is symplectic, so with friction and damping off the energy error stays bounded
   (no drift), and it costs one force evaluation per step. Its stability limit is
   omega_max dt < 2 for the stiffest mode. The stiffest mode is a short cable against the drum's
   reflected inertia I / radius^2 and the platform: k = EA / L = 20 kN/m / L [m] on the paper
   device, omega = sqrt(k / m_red) ~ 560 rad/s / sqrt(L) with m_red ~ 0.10 kg, so
   omega dt ~ 0.06 / sqrt(L) at 10 kHz: a stability margin of about 30 (cables down to 1 mm
   before the limit) and a phase error of the cable mode of order (omega dt)^2 / 24 < 0.1 %.
5. the sensor's first-order low-pass of f_hand - m_h p_ddot (:mod:`.sensor`) at the physics rate.

The hand's target (position and velocity, or force) is interpolated linearly across the control
period. Motor torques are held over the period (zero-order hold, as a drive does).

The sub-step kernel :func:`lumped_substeps` is numba-jitted when numba is installed (the ``fast``
extra) and runs as plain Python otherwise; see :mod:`._jit`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..device.spec import DeviceSpec
from ..errors import ConfigurationError
from ._jit import HAVE_NUMBA, maybe_jit
from .cable import cable_damping_coefficient, cable_elastic_energy, cable_elastic_tension
from .hand import HandModel
from .plant import Plant, start_tensions
from .reel import reel_velocity_step
from .sensor import lowpass_coefficient

__all__ = ["LumpedPlant", "lumped_substeps"]

GRAVITY = 9.81

# state layout
_P, _V, _A, _S, _W, _TH = 0, 3, 6, 9, 12, 13
# params layout
(_DT, _RADIUS, _INERTIA, _VISCOUS, _COULOMB, _EA, _ZETA, _MEFF, _MTOT, _FGZ, _MHANDLE, _ALPHA,
 _HMODE, _HK, _HB, _HMASS) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 16, 19)
_NPARAMS = 20
# cables layout: 5 numbers per cable
_CB = 5


@maybe_jit
def lumped_substeps(state, cables, params, inputs, outputs, m, nsub):
    """Advance the lumped plant by ``nsub`` physics steps (numba-compatible kernel).

    Args:
        state: p(3), p_dot(3), p_ddot(3), sensor low-pass(3), motor work [J], theta(m),
            theta_dot(m); updated in place.
        cables: Per cable: effective anchor b_i = a_i - r_i (3) [m], free length at theta = 0
            L_i0 [m], active flag (1 attached, 0 cut).
        params: Scalars (see the layout constants of this module).
        inputs: Torques tau (m) [N m], then the hand's target at the period's start
            x0(3), v0(3) and end x1(3), v1(3) (position mode) or forces f0 in x0, f1 in x1.
        outputs: Tensions (m) [N] and the hand's force on the handle (3) [N] at the last step,
            then scratch (m), then the cable paid out radius * theta (m) [m].
        m: Number of cables.
        nsub: Number of physics steps.
    """
    dt = params[_DT]
    radius = params[_RADIUS]
    inertia = params[_INERTIA]
    viscous = params[_VISCOUS]
    coulomb = params[_COULOMB]
    ea = params[_EA]
    zeta = params[_ZETA]
    meff = params[_MEFF]
    inv_mass = 1.0 / params[_MTOT]
    fgz = params[_FGZ]
    mhandle = params[_MHANDLE]
    alpha = params[_ALPHA]
    mode = params[_HMODE]
    hmass = params[_HMASS]
    kx = params[_HK]
    ky = params[_HK + 1]
    kz = params[_HK + 2]
    bx_ = params[_HB]
    by_ = params[_HB + 1]
    bz_ = params[_HB + 2]
    px = state[_P]
    py = state[_P + 1]
    pz = state[_P + 2]
    vx = state[_V]
    vy = state[_V + 1]
    vz = state[_V + 2]
    sx = state[_S]
    sy = state[_S + 1]
    sz = state[_S + 2]
    work = state[_W]
    th0 = _TH
    om0 = _TH + m
    hfx = 0.0
    hfy = 0.0
    hfz = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    h0 = m
    for k in range(nsub):
        s = (k + 0.5) / nsub
        fx = 0.0
        fy = 0.0
        fz = fgz
        for i in range(m):
            base = i * _CB
            tension = 0.0
            el = 0.0
            if cables[base + 4] > 0.5:
                dx = px - cables[base]
                dy = py - cables[base + 1]
                dz = pz - cables[base + 2]
                rho = math.sqrt(dx * dx + dy * dy + dz * dz)
                theta = state[th0 + i]
                omega = state[om0 + i]
                free = cables[base + 3] + radius * theta
                el = cable_elastic_tension(rho, free, ea)
                if el > 0.0:
                    inv = 1.0 / rho
                    ux = dx * inv
                    uy = dy * inv
                    uz = dz * inv
                    rate = ux * vx + uy * vy + uz * vz - radius * omega
                    c = cable_damping_coefficient(free, ea, zeta, meff)
                    tension = el + c * rate
                    if tension < 0.0:
                        tension = 0.0
                    fx -= tension * ux
                    fy -= tension * uy
                    fz -= tension * uz
            outputs[i] = tension
            # reel: cable pull (generalised force of U, see cable.py) minus the motor torque
            drive = radius * (tension + el * el / (2.0 * ea)) - inputs[i]
            outputs[m + 3 + i] = drive
        # the hand
        if mode == 1.0:
            tx = inputs[h0] + s * (inputs[h0 + 6] - inputs[h0])
            ty = inputs[h0 + 1] + s * (inputs[h0 + 7] - inputs[h0 + 1])
            tz = inputs[h0 + 2] + s * (inputs[h0 + 8] - inputs[h0 + 2])
            wx = inputs[h0 + 3] + s * (inputs[h0 + 9] - inputs[h0 + 3])
            wy = inputs[h0 + 4] + s * (inputs[h0 + 10] - inputs[h0 + 4])
            wz = inputs[h0 + 5] + s * (inputs[h0 + 11] - inputs[h0 + 5])
            gx = kx * (tx - px) + bx_ * (wx - vx)
            gy = ky * (ty - py) + by_ * (wy - vy)
            gz = kz * (tz - pz) + bz_ * (wz - vz)
        elif mode == 2.0:
            gx = inputs[h0] + s * (inputs[h0 + 6] - inputs[h0])
            gy = inputs[h0 + 1] + s * (inputs[h0 + 7] - inputs[h0 + 1])
            gz = inputs[h0 + 2] + s * (inputs[h0 + 8] - inputs[h0 + 2])
        else:
            gx = 0.0
            gy = 0.0
            gz = 0.0
        ax = (fx + gx) * inv_mass
        ay = (fy + gy) * inv_mass
        az = (fz + gz) * inv_mass
        # symplectic Euler: velocities, then positions with the new velocities
        vx += dt * ax
        vy += dt * ay
        vz += dt * az
        px += dt * vx
        py += dt * vy
        pz += dt * vz
        for i in range(m):
            omega = reel_velocity_step(
                state[om0 + i], outputs[m + 3 + i], inertia, viscous, coulomb, dt
            )
            state[om0 + i] = omega
            state[th0 + i] += dt * omega
            work -= inputs[i] * omega * dt
        # the hand's force on the handle and the sensor's low-pass
        hfx = gx - hmass * ax
        hfy = gy - hmass * ay
        hfz = gz - hmass * az
        sx += alpha * (hfx - mhandle * ax - sx)
        sy += alpha * (hfy - mhandle * ay - sy)
        sz += alpha * (hfz - mhandle * az - sz)
    state[_P] = px
    state[_P + 1] = py
    state[_P + 2] = pz
    state[_V] = vx
    state[_V + 1] = vy
    state[_V + 2] = vz
    state[_A] = ax
    state[_A + 1] = ay
    state[_A + 2] = az
    state[_S] = sx
    state[_S + 1] = sy
    state[_S + 2] = sz
    state[_W] = work
    outputs[m] = hfx
    outputs[m + 1] = hfy
    outputs[m + 2] = hfz
    for i in range(m):
        outputs[2 * m + 3 + i] = radius * state[th0 + i]


class LumpedPlant(Plant):
    """Point-mass platform + handle, m elastic cables, m reels (see the module docstring).

    Args:
        spec: The device.
        start_position: Platform point P at t = 0, base frame [m], shape (3,).
        hand: The hand on the handle (already bound to the start pose), or ``None``.
        control_dt: Control period [s]; torques are held over it.
        substeps: Physics steps per control period.
        gravity: Whether real gravity (-z, 9.81 m/s^2) acts on the platform and handle.
        start_velocity: Platform velocity at t = 0, base frame [m/s].
        initial_tension: Least cable tension of the static pretension at t = 0 [N]; ``None`` uses
            ``spec.actuator.min_tension``. The start is a static equilibrium (gravity held by the
            cables) when the initial torques are applied.
        friction: Whether the reels' viscous and Coulomb friction act.
        cable_damping: Whether the cables' axial damping acts.
    """

    def __init__(
        self,
        spec: DeviceSpec,
        start_position: Sequence[float],
        *,
        hand: HandModel | None = None,
        control_dt: float = 1e-3,
        substeps: int = 10,
        gravity: bool = True,
        start_velocity: Sequence[float] = (0.0, 0.0, 0.0),
        initial_tension: float | None = None,
        friction: bool = True,
        cable_damping: bool = True,
    ) -> None:
        super().__init__(spec, start_position, hand, control_dt, substeps, gravity)
        m = self.n_cables
        mech = spec.mechanism
        reel = spec.reel
        ea = spec.cable_stiffness_ea
        tmin = spec.actuator.min_tension if initial_tension is None else float(initial_tension)
        p0 = self.start_position
        moving = spec.platform.mass + spec.sensor.handle_mass
        self.physical_mass = moving
        hand_mass = hand.mass if hand is not None else 0.0
        self.total_mass = moving + hand_mass
        self.gravity_force_z = -moving * GRAVITY if gravity else 0.0
        tensions = start_tensions(mech, p0, (0.0, 0.0, self.gravity_force_z), tmin)
        rho0 = mech.cable_lengths(p0)
        free0 = rho0 * ea / (ea + tensions)
        self.start_lengths = [float(v) for v in rho0]
        reflected = reel.rotor_inertia / reel.radius**2
        meff = moving * reflected / (moving + reflected)
        params = [0.0] * _NPARAMS
        params[_DT] = self.dt
        params[_RADIUS] = reel.radius
        params[_INERTIA] = reel.rotor_inertia
        params[_VISCOUS] = reel.viscous_friction if friction else 0.0
        params[_COULOMB] = reel.coulomb_friction if friction else 0.0
        params[_EA] = ea
        params[_ZETA] = spec.cable.damping_ratio if cable_damping else 0.0
        params[_MEFF] = meff
        params[_MTOT] = self.total_mass
        params[_FGZ] = self.gravity_force_z
        params[_MHANDLE] = spec.sensor.handle_mass
        params[_ALPHA] = lowpass_coefficient(spec.sensor.bandwidth, self.dt)
        if hand is not None:
            params[_HMODE] = 1.0 if hand.mode == "position" else 2.0
            params[_HK : _HK + 3] = list(hand.stiffness)
            params[_HB : _HB + 3] = list(hand.damping)
            params[_HMASS] = hand.mass
        cables = []
        for i in range(m):
            b = mech.effective_anchors[i]
            cables += [float(b[0]), float(b[1]), float(b[2]), float(free0[i]), 1.0]
        state = [0.0] * (_TH + 2 * m)
        v0 = [float(v) for v in start_velocity]
        if len(v0) != 3 or not all(math.isfinite(v) for v in v0):
            raise ConfigurationError("start_velocity", list(start_velocity), "3 finite numbers")
        state[_P : _P + 3] = [float(v) for v in p0]
        state[_V : _V + 3] = v0
        self._wrap = np.array if HAVE_NUMBA else list
        self._state = self._wrap(state, dtype=float) if HAVE_NUMBA else state
        self._cables = self._wrap(cables, dtype=float) if HAVE_NUMBA else cables
        self._params = self._wrap(params, dtype=float) if HAVE_NUMBA else params
        self._inputs = np.zeros(m + 12) if HAVE_NUMBA else [0.0] * (m + 12)
        self._outputs = np.zeros(3 * m + 3) if HAVE_NUMBA else [0.0] * (3 * m + 3)
        self._ea = ea
        self._m = m
        self._anchor_rows = [tuple(float(v) for v in row) for row in mech.effective_anchors]
        self._hand_mode = 0 if hand is None else (1 if hand.mode == "position" else 2)
        hold = [reel.radius * (t + (t * t) / (2.0 * ea)) for t in tensions]
        self.initial_torques = [float(v) for v in hold]
        self._tensions = [float(t) for t in tensions]
        self._applied = list(self.initial_torques)
        self._read_state()

    # ------------------------------------------------------------------ stepping
    def step(self, torques: Sequence[float]) -> None:
        """Advance one control period with the applied (already limited) torques [N m]."""
        m = self._m
        inputs = self._inputs
        for i in range(m):
            inputs[i] = torques[i]
        self._applied = list(torques)
        hand = self.hand
        t0 = self.time
        t1 = t0 + self.control_dt
        if hand is not None:
            a = hand.target(t0)
            b = hand.target(t1)
            if self._hand_mode == 1:
                va = hand.target_rate(t0)
                vb = hand.target_rate(t1)
            else:
                va = vb = (0.0, 0.0, 0.0)
            inputs[m : m + 3] = a
            inputs[m + 3 : m + 6] = va
            inputs[m + 6 : m + 9] = b
            inputs[m + 9 : m + 12] = vb
        lumped_substeps(
            self._state, self._cables, self._params, inputs, self._outputs, m, self.substeps
        )
        self._steps += 1
        self.time = self._steps * self.control_dt
        self._read_state()

    def _read_state(self) -> None:
        if HAVE_NUMBA:
            self._s = self._state.tolist()
            self._o = self._outputs.tolist()
        else:
            self._s = list(self._state)
            self._o = list(self._outputs)
        if not self._steps:
            m = self._m
            self._o[:m] = self._tensions

    @property
    def position(self) -> tuple[float, float, float]:
        """Platform point P, base frame [m]."""
        s = self._s
        return (s[0], s[1], s[2])

    @property
    def velocity(self) -> tuple[float, float, float]:
        """Velocity of P, base frame [m/s]."""
        s = self._s
        return (s[3], s[4], s[5])

    @property
    def acceleration(self) -> tuple[float, float, float]:
        """Acceleration of P over the last physics step, base frame [m/s^2]."""
        s = self._s
        return (s[6], s[7], s[8])

    @property
    def sensor_state(self) -> tuple[float, float, float]:
        """The sensor's low-passed true force f_hand - m_h a, base frame [N]."""
        s = self._s
        return (s[9], s[10], s[11])

    @property
    def motor_work(self) -> float:
        """Work done by the motors on the reels since t = 0 [J]."""
        return self._s[12]

    @property
    def reel_angles(self) -> list[float]:
        """Reel angles theta_i since t = 0 [rad] (positive pays out)."""
        return self._s[_TH : _TH + self._m]

    @property
    def reel_rates(self) -> list[float]:
        """Reel rates theta_dot_i [rad/s]."""
        return self._s[_TH + self._m : _TH + 2 * self._m]

    @property
    def paid_out(self) -> list[float]:
        """Cable paid out by each drum since t = 0, radius * theta_i [m]."""
        m = self._m
        return self._o[2 * m + 3 : 3 * m + 3]

    # ------------------------------------------------------------------ faults and truth
    def cut_cable(self, cable: int) -> None:
        """Detach cable ``cable`` (0-based) from the platform: it never pulls again."""
        self._cables[cable * _CB + 4] = 0.0

    @property
    def tensions(self) -> list[float]:
        """Cable tensions t_i at the end of the last physics step [N]."""
        return self._o[: self._m]

    @property
    def applied_torques(self) -> list[float]:
        """Motor torques applied over the last period [N m] (positive winds in)."""
        return list(self._applied)

    @property
    def hand_force(self) -> tuple[float, float, float]:
        """The hand's force on the handle at the last physics step, base frame [N]."""
        o = self._o
        m = self._m
        return (o[m], o[m + 1], o[m + 2])

    def cable_lengths(self) -> list[float]:
        """True geometric cable lengths |p + r_i - a_i| [m]."""
        s = self._s
        px, py, pz = s[0], s[1], s[2]
        b = self._anchor_rows
        sqrt = math.sqrt
        return [sqrt((px - x) ** 2 + (py - y) ** 2 + (pz - z) ** 2) for x, y, z in b]

    def free_lengths(self) -> list[float]:
        """Unstretched span lengths L_i = L_i0 + radius theta_i [m]."""
        r = self.spec.reel.radius
        return [
            self._cables[i * _CB + 3] + r * th for i, th in enumerate(self.reel_angles)
        ]

    def energy(self) -> dict[str, float]:
        """Mechanical energy terms [J]: kinetic (platform, hand and reels), gravity, cables, and
        the work done by the motors; ``total`` = kinetic + gravity + elastic - motor work is
        conserved with friction and damping off and constant torques."""
        v2 = sum(v * v for v in self.velocity)
        kinetic = 0.5 * self.total_mass * v2
        inertia = self.spec.reel.rotor_inertia
        reels = 0.5 * inertia * sum(w * w for w in self.reel_rates)
        gravity = -self.gravity_force_z * self.position[2]
        ea = self._ea
        elastic = 0.0
        for i, (rho, free) in enumerate(
            zip(self.cable_lengths(), self.free_lengths(), strict=True)
        ):
            if self._cables[i * _CB + 4] > 0.5:
                elastic += cable_elastic_energy(rho, free, ea)
        total = kinetic + reels + gravity + elastic - self.motor_work
        return {
            "kinetic": kinetic,
            "reels": reels,
            "gravity": gravity,
            "elastic": elastic,
            "motor_work": self.motor_work,
            "total": total,
        }
