"""Proxy (god-object) rendering, friction, moving and movable objects, against independent truth.

The closed loops here are an ideal admittance device: the goal is the virtual mass's position,
integrated semi-implicitly, (m 1 + dt C) v' = m v + dt f, with C = c 1 + the contact damping,
pushed by an impedance hand (a spring and damper toward scripted targets) or a constant force.
"""

from __future__ import annotations

import numpy as np
import pytest

from cablehaptics.environment import Body, Box, Mesh, Motion, Plane, Scene, Sphere, World
from cablehaptics.experiments.metrics import force_direction_jumps
from meshes import box as box_mesh
from meshes import l_prism

DT = 1e-3
K = 2e4


def _plates():
    top = 0.5005
    plate = Box((0.0, 0.0, 0.5), (0.2, 0.2, 0.001), stiffness=K, damping=50.0, name="plate")
    v, f = box_mesh((0.1, 0.1, 0.0005), (0.0, 0.0, 0.5))
    mesh = Mesh(v, f, stiffness=K, damping=50.0, name="plate")
    return top, {"box": plate, "mesh": mesh}


@pytest.mark.parametrize("kind", ["box", "mesh"])
def test_a_thin_plate_crossed_at_2_m_per_s_is_never_popped_through(kind):
    top, plates = _plates()
    plate = plates[kind]
    goals = [(0.01, 0.02, z) for z in np.arange(0.52, 0.47, -2.0 * DT)]  # 2 m/s down
    world = World(Scene([plate]))
    fz = []
    for g in goals:
        c = world.step(g, DT)
        assert c.proxy[2] >= top  # never below the top face, never through
        fz.append(c.force[2])
    fz = np.array(fz)
    assert np.all(fz >= 0.0)  # the force never flips
    assert fz[-1] == pytest.approx(K * (top - goals[-1][2]), rel=1e-4)
    # The paper's penalty law: the goal passes through (at most one step inside the plate, with
    # a force that may point either way) and nothing holds it below.
    penalty = World(Scene([plate], rendering="penalty"))
    pz = np.array([penalty.step(g, DT).force[2] for g in goals])
    assert pz[-1] == 0.0 and np.count_nonzero(pz) <= 1


@pytest.mark.parametrize("kind", ["box", "mesh"])
def test_a_plate_moving_at_1_m_per_s_into_a_still_handle_pushes_it(kind):
    top, plates = _plates()
    moving = plates[kind].with_motion(Motion(velocity=(0.0, 0.0, 1.0)))
    goal = (0.01, 0.02, 0.53)
    world = World(Scene([moving]))
    previous = 0.0
    for k in range(1, 61):
        c = world.step(goal, DT)
        plate_top = top + 1.0 * k * DT
        assert c.proxy[2] >= plate_top - 1e-12  # above the plate's current top
        assert c.force[2] >= 0.0  # never flips
        if plate_top > goal[2]:
            assert c.force[2] == pytest.approx(K * (plate_top - goal[2]), rel=1e-3, abs=0.01)
            assert c.force[2] > previous
        previous = c.force[2]
    assert previous > 0.5 * K * 0.03
    penalty = World(Scene([moving], rendering="penalty"))
    pz = np.array([penalty.step(goal, DT).force[2] for _ in range(60)])
    assert pz[-1] == 0.0  # the penalty law: the plate passed over the handle


def test_stick_slip_breakaway_at_the_static_force_and_sliding_at_the_dynamic():
    mu_s, mu_d = 0.6, 0.35
    floor = Plane((0, 0, 0), (0, 0, 1), stiffness=K, damping=0.0, static_friction=mu_s,
                  dynamic_friction=mu_d)
    world = World(Scene([floor]))
    depth = 0.005
    world.step((0.0, 0.0, 0.01), DT)
    for _ in range(5):
        world.step((0.0, 0.0, -depth), DT)
    speed = 0.05
    tangential, normal, stuck = [], [], []
    for k in range(1, 600):
        c = world.step((speed * k * DT, 0.0, -depth), DT)
        tangential.append(-c.force[0])
        normal.append(c.force[2])
        stuck.append(world.sticking)
    t = np.array(tangential)
    n = np.array(normal)
    assert np.allclose(n, K * (depth + 1e-7))
    first_slip = int(np.argmin(stuck))
    # Sticking: the tangential force is the spring K s, up to the static cone.
    assert np.allclose(t[:first_slip], K * speed * DT * np.arange(1, first_slip + 1))
    breakaway = t[:first_slip].max()
    assert mu_s * n[0] - K * speed * DT <= breakaway <= mu_s * n[0]
    # Sliding: exactly the dynamic friction force.
    assert np.allclose(t[first_slip:], mu_d * n[first_slip:], rtol=1e-9)
    # Stopping the goal: the proxy sticks again and holds the force within the cone.
    hold = world.step((speed * 599 * DT, 0.0, -depth), DT)
    assert world.sticking and -hold.force[0] <= mu_s * hold.force[2]


def _loop(world, steps, hand_target=None, push=None, m=0.5, c=4.0, p0=(0, 0, 0),
          k_hand=300.0, b_hand=20.0):
    """An ideal admittance device pushed by a hand; returns positions and contact forces."""
    p = np.array(p0, float)
    v = np.zeros(3)
    ps, fs = [], []
    for k in range(steps):
        contact = world.step(p, DT)
        f = contact.force.copy()
        if hand_target is not None:
            f += k_hand * (hand_target(k * DT) - p) - b_hand * v
        if push is not None:
            f += push
        a = m * np.eye(3) + DT * (c * np.eye(3) + contact.damping_matrix)
        v = np.linalg.solve(a, m * v + DT * f)
        p = p + DT * v
        ps.append(p.copy())
        fs.append(contact.force)
    return np.array(ps), np.array(fs)


def _edge_target(t):
    # Press 2 cm into the top face, slide past the edge (x = 0.1), press into the side face.
    pts = [(0.0, (0.0, 0.0, 0.11)), (0.3, (0.0, 0.0, 0.08)), (1.1, (0.12, 0.0, 0.08)),
           (1.6, (0.08, 0.0, -0.04)), (2.0, (0.08, 0.0, -0.04))]
    ts = [q[0] for q in pts]
    return np.array([np.interp(t, ts, [q[1][i] for q in pts]) for i in range(3)])


def test_sliding_over_a_convex_box_edge_turns_the_force_smoothly():
    cube = Box((0.0, 0.0, 0.0), (0.2, 0.4, 0.2), stiffness=K, damping=100.0, name="box",
               edge_exponent=2.0)
    world = World(Scene([cube]))
    _, fs = _loop(world, 2000, _edge_target, p0=(0.0, 0.0, 0.105))
    jumps = force_direction_jumps(fs)
    in_contact = np.linalg.norm(fs, axis=1) > 1e-6
    assert in_contact[400:1000].all() and in_contact[1700:].any()  # top, then the side face
    assert jumps.max() <= 2.0
    # The paper's weighted normal (p = 2) on the same loop turns by far more in one step.
    penalty = World(Scene([cube], rendering="penalty"))
    _, pf = _loop(penalty, 2000, _edge_target, p0=(0.0, 0.0, 0.105))
    assert force_direction_jumps(pf).max() > 10.0


@pytest.mark.parametrize("kind", ["planes", "mesh"])
def test_a_concave_corner_settles_without_jitter(kind):
    if kind == "planes":
        objects = [Plane((0, 0, 0), (0, 0, 1), stiffness=K, damping=100.0, name="floor"),
                   Plane((0, 0, 0), (1, 0, 0), stiffness=K, damping=100.0, name="wall")]
        start = (0.05, 0.02, 0.05)
    else:
        # The inner corner of an L prism: the faces x = 0.05 and y = 0.05 meet at (0.05, 0.05).
        v, f = l_prism(0.05, 0.05)
        objects = [Mesh(v, f, stiffness=K, damping=100.0, name="L")]
        start = (0.08, 0.08, 0.025)
    world = World(Scene(objects))
    push = np.array([-10.0, 0.0, -10.0]) if kind == "planes" else np.array([-10.0, -10.0, 0.0])
    ps, fs = _loop(world, 3000, push=push, p0=start)
    tail = fs[-500:]
    # It settles: the contact balances the push, and nothing moves any more.
    assert np.allclose(tail[-1], -push, atol=1e-6)
    assert np.ptp(tail, axis=0).max() < 1e-6
    assert np.ptp(ps[-500:], axis=0).max() < 1e-9
    assert force_direction_jumps(fs).max() < 45.0


def test_a_box_pushed_along_a_table_conserves_momentum():
    table = Plane((0, 0, 0), (0, 0, 1), stiffness=2e4, damping=50.0, name="table")
    crate = Box((0.0, 0.0, 0.05), (0.1, 0.1, 0.1), stiffness=K, damping=0.0, name="crate",
                static_friction=0.3, dynamic_friction=0.2).with_body(Body(0.4))
    world = World(Scene([table, crate], gravity_force=(0, 0, 0)))
    # settle the crate on the table
    for _ in range(300):
        world.step((-0.2, 0.0, 0.05), DT)
    m, c = 0.5, 4.0
    body0 = world.body("crate")
    p = np.array([-0.08, 0.0, 0.05])
    v = np.zeros(3)
    external = np.zeros(3)  # impulses on the virtual mass from outside: the hand and c v
    user_on_mass = np.zeros(3)
    hand = lambda t: np.array([-0.08 + 0.2 * t, 0.0, 0.05])  # noqa: E731
    p_mass0 = m * v
    for k in range(1500):
        contact = world.step(p, DT)
        f_hand = 300.0 * (hand(k * DT) - p) - 20.0 * v
        a = m * np.eye(3) + DT * (c * np.eye(3) + contact.damping_matrix)
        v_new = np.linalg.solve(a, m * v + DT * (f_hand + contact.force))
        external += DT * (f_hand - c * v_new - contact.damping_matrix @ v_new)
        user_on_mass += DT * contact.force
        v = v_new
        p = p + DT * v
    body = world.body("crate")
    assert body.position[0] - body0.position[0] > 0.1  # it was pushed along
    assert np.linalg.norm(user_on_mass) > 0.5
    # Action and reaction: the body received exactly minus the user's contact impulse.
    np.testing.assert_allclose(body.user_impulse - body0.user_impulse, -user_on_mass,
                               rtol=1e-9, atol=1e-12)
    # Total momentum: virtual mass + box changes by the external impulses (hand, damping,
    # gravity and the table on the box).
    d_total = (m * v - p_mass0) + body.mass * (body.velocity - body0.velocity)
    world_impulse = body.world_impulse - body0.world_impulse
    np.testing.assert_allclose(d_total, external + world_impulse, rtol=1e-9, atol=1e-9)


def test_sliding_over_a_sphere_keeps_contact_like_the_penalty_law():
    ball = Sphere((0.0, 0.0, 0.0), 0.06, stiffness=K, damping=100.0)

    def target(t):
        a = min(max(t - 0.5, 0.0), 1.0) * np.pi / 2
        r = 0.04 if t > 0.3 else 0.08
        return np.array([r * np.sin(a), 0.0, r * np.cos(a)])

    depth = {}
    for rendering in ("proxy", "penalty"):
        world = World(Scene([ball], rendering=rendering))
        ps, fs = _loop(world, 1800, target, p0=(0.0, 0.0, 0.07))
        g = np.linalg.norm(ps, axis=1) - 0.06
        inside = g < -1e-5
        assert np.all(np.linalg.norm(fs[1:][inside[:-1]], axis=1) > 0.0)  # never lost
        depth[rendering] = -g.min()
    # The hand's 300 N/m pulls 2 cm in: about 6 N, 0.3 mm at K_c, plus the slide's dynamics.
    assert depth["proxy"] < 2e-3
    assert depth["proxy"] == pytest.approx(depth["penalty"], rel=0.5)
