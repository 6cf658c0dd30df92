"""Independent reference: recursive Newton-Euler for a planar serial chain of rigid bodies.

Written from the link frames directly (no Lagrangian, no shared code with plant/): each body
is (link index, distance of its centre of mass along the link, mass, inertia about the CoM).
Used by the tests to check the closed-form H(q) and h(q, qd) of plant.dynamics.
"""
import numpy as np


def cross_z(w, r):
    """(0, 0, w) x (r_x, r_y, 0) -> planar vector."""
    return np.array([-w * r[1], w * r[0]])


def cross2(a, b):
    """z component of a x b for planar vectors."""
    return a[0] * b[1] - a[1] * b[0]


def point_mass_bodies(lengths, masses, payload):
    """The SPEC's model: a point mass at each link's distal end, the payload at the tip."""
    bodies = [(i, lengths[i], masses[i], 0.0) for i in range(3)]
    bodies.append((2, lengths[2], payload, 0.0))
    return bodies


def rnea(lengths, bodies, q, qd, qdd):
    """Joint torques that produce qdd at (q, qd) with no external load (no gravity)."""
    n = len(lengths)
    theta = np.cumsum(q)
    omega = np.cumsum(qd)
    alpha = np.cumsum(qdd)
    u = np.array([[np.cos(t), np.sin(t)] for t in theta])
    # forward: acceleration of each joint's origin
    a_joint = [np.zeros(2)]
    for i in range(n):
        r = lengths[i] * u[i]
        a_joint.append(a_joint[i] + cross_z(alpha[i], r) - omega[i] ** 2 * r)
    # backward: force f_i and moment n_i (about joint i) that link i-1 exerts on link i
    f_next, n_next = np.zeros(2), 0.0
    tau = np.zeros(n)
    for i in reversed(range(n)):
        f_i, n_i = f_next.copy(), n_next + cross2(lengths[i] * u[i], f_next)
        for link, c, m, inertia in bodies:
            if link != i:
                continue
            rc = c * u[i]
            a_c = a_joint[i] + cross_z(alpha[i], rc) - omega[i] ** 2 * rc
            f_i = f_i + m * a_c
            n_i += inertia * alpha[i] + cross2(rc, m * a_c)
        tau[i] = n_i
        f_next, n_next = f_i, n_i
    return tau


def mass_matrix(lengths, bodies, q):
    return np.column_stack([rnea(lengths, bodies, q, np.zeros(3), e) for e in np.eye(3)])


def bias(lengths, bodies, q, qd):
    return rnea(lengths, bodies, q, qd, np.zeros(3))


def body_positions_velocities(lengths, bodies, q, qd):
    """Positions, velocities and absolute angular velocities of each body's CoM."""
    theta, omega = np.cumsum(q), np.cumsum(qd)
    joints, vjoints = [np.zeros(2)], [np.zeros(2)]
    for i in range(3):
        r = lengths[i] * np.array([np.cos(theta[i]), np.sin(theta[i])])
        joints.append(joints[i] + r)
        vjoints.append(vjoints[i] + cross_z(omega[i], r))
    out = []
    for link, c, m, inertia in bodies:
        rc = c * np.array([np.cos(theta[link]), np.sin(theta[link])])
        out.append((joints[link] + rc, vjoints[link] + cross_z(omega[link], rc), omega[link],
                    m, inertia))
    return out


def angular_momentum_about_base(lengths, bodies, q, qd):
    return sum(m * cross2(p, v) + inertia * w
               for p, v, w, m, inertia in body_positions_velocities(lengths, bodies, q, qd))


def kinetic_energy(lengths, bodies, q, qd):
    return sum(0.5 * m * v @ v + 0.5 * inertia * w * w
               for _, v, w, m, inertia in body_positions_velocities(lengths, bodies, q, qd))
