"""Pair geometry, one definition each: the minimum image, the lever arms, and the net contact force
and torque on every grain (eq. 8 conventions; the DEM kernel's scalar twin is
:func:`beadpack.engine.pair_kernel._min_image`).
"""

from __future__ import annotations

import numpy as np

from beadpack.engine.state import Contacts


def minimum_image(d: np.ndarray, L: np.ndarray) -> np.ndarray:
    """The periodic image of separation vectors ``d`` (…, 3) nearest to 0 in a cell of lengths ``L``."""
    return d - L * np.rint(d / L)


def lever_arms(c: Contacts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre distance d and lever arms ``l_i = R_i d/(R_i+R_j)``, ``l_j = R_j d/(R_i+R_j)`` (eq. 8).

    They sum to d, as in the DEM kernel, so a rigid rotation of a pair moves neither contact point
    relative to the other.
    """
    d = np.linalg.norm(c.branch, axis=1) if len(c) else np.zeros(0)
    s = c.r_i + c.r_j
    return d, c.r_i * d / s, c.r_j * d / s


def net_force_torque(c: Contacts, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Net contact force and torque (n, 3) on each grain from the contacts' elastic forces.

    Grain j receives ``F = N n + T``, grain i ``-F``; the torques are ``-l_i n × T`` on i and
    ``-l_j n × T`` on j.
    """
    f = np.zeros((n, 3))
    t = np.zeros((n, 3))
    if not len(c):
        return f, t
    F = c.force
    _, li, lj = lever_arms(c)
    q = np.cross(c.normal, c.T)
    for a in range(3):
        f[:, a] = np.bincount(c.j, F[:, a], n) - np.bincount(c.i, F[:, a], n)
        t[:, a] = np.bincount(c.i, -(li * q[:, a]), n) + np.bincount(c.j, -(lj * q[:, a]), n)
    return f, t
