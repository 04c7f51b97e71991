"""Pair geometry, one definition each: the minimum image, the lever arms, and the net contact force and torque
on every grain (eq. 8 conventions).

:func:`minimum_image` works on numpy arrays; :func:`min_image` is its jitted scalar twin, used by every numba
kernel (pair forces, neighbour lists, the enthalpy minimiser, the list-rebuild check).  :func:`pair_overlaps` is the
jitted form of ``minimum_image`` and the norm over a pair list, with ``minimum_image``'s own formula (any
separation, not only those of grains inside the cell), for :meth:`beadpack.engine.state.Packing.pair_geometry`.
This module imports no other beadpack module, so that :mod:`beadpack.engine.state` can use it.
"""

from __future__ import annotations

import numba as nb
import numpy as np


def minimum_image(d: np.ndarray, L: np.ndarray) -> np.ndarray:
    """The periodic image of separation vectors ``d`` (…, 3) nearest to 0 in a cell of lengths ``L``."""
    return d - L * np.rint(d / L)


@nb.njit(cache=True, fastmath=True, inline="always")
def min_image(d, length):
    """Scalar twin of :func:`minimum_image` for one coordinate difference, by one shift.

    Equal to ``d - length * rint(d / length)`` for ``|d| < 1.5 length``, which holds for positions inside
    the cell, as every kernel keeps them (:func:`beadpack.engine.dynamics.integrate_particles` wraps them
    into [0, L)).  Predictable branches beat ``rint`` and a division in the pair loop.
    """
    if d > 0.5 * length:
        return d - length
    if d < -0.5 * length:
        return d + length
    return d


@nb.njit(cache=True)
def pair_overlaps(pos, radius, L, pair_i, pair_j):
    """Branch vectors ``b`` (m, 3) from i to the nearest image of j, their lengths ``d`` and the overlaps
    ``h = R_i + R_j − d`` of the pairs ``(pair_i[k], pair_j[k])``, in one pass.

    The same floating-point operations as ``minimum_image(pos[j] - pos[i], L)``, ``np.linalg.norm(b, axis=1)``
    and ``radius[i] + radius[j] - d`` (no fastmath, so no reassociation or fused multiply-add): bit for bit
    their results, without the temporaries (``tests/test_contact.py``).
    """
    m = pair_i.shape[0]
    b = np.empty((m, 3))
    d = np.empty(m)
    h = np.empty(m)
    for k in range(m):
        i = pair_i[k]
        j = pair_j[k]
        s = 0.0
        for a in range(3):
            x = pos[j, a] - pos[i, a]
            x = x - L[a] * np.rint(x / L[a])
            b[k, a] = x
            s += x * x
        d[k] = np.sqrt(s)
        h[k] = radius[i] + radius[j] - d[k]
    return b, d, h


@nb.njit(cache=True)
def take_rows(a, rows):
    """``a[rows]`` for a 2-d float array and an index array: the same rows, several times faster than numpy's
    fancy indexing of narrow rows."""
    out = np.empty((rows.shape[0], a.shape[1]))
    for k in range(rows.shape[0]):
        for c in range(a.shape[1]):
            out[k, c] = a[rows[k], c]
    return out


def lever_arms(c) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre distance d and lever arms ``l_i = R_i d/(R_i+R_j)``, ``l_j = R_j d/(R_i+R_j)`` (eq. 8).

    ``c`` is a :class:`~beadpack.engine.state.Contacts` record.  The arms sum to d, as in the DEM kernel, so
    a rigid rotation of a pair moves neither contact point relative to the other.  Polydisperse: exact for
    any radii (each contact's own R_i, R_j).
    """
    d = np.linalg.norm(c.branch, axis=1) if len(c) else np.zeros(0)
    s = c.r_i + c.r_j
    return d, c.r_i * d / s, c.r_j * d / s


@nb.njit(cache=True)
def _pair_sums(i, j, f, n):
    gain = np.zeros((n, 3))
    loss = np.zeros((n, 3))
    for k in range(i.shape[0]):
        for a in range(3):
            gain[j[k], a] += f[k, a]
            loss[i[k], a] += f[k, a]
    return gain - loss


def pair_sums(i: np.ndarray, j: np.ndarray, f: np.ndarray, n: int) -> np.ndarray:
    """Net force (n, 3) on each grain from pair forces ``f`` (k, 3) that i exerts on j (j gets +f, i −f).

    In one jitted pass, bit for bit ``np.bincount(j, f[:, a], n) − np.bincount(i, f[:, a], n)`` per axis: each
    sum runs over the pairs in order, as bincount's does (``tests/test_contact.py``).
    """
    return _pair_sums(np.asarray(i), np.asarray(j), np.asarray(f, dtype=np.float64), int(n))


def net_force_torque(c, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Net contact force and torque (n, 3) on each grain from the elastic forces of the contacts ``c``.

    Grain j receives ``F = N n + T``, grain i ``-F``; the torques are ``-l_i n × T`` on i and
    ``-l_j n × T`` on j (:func:`lever_arms`).
    """
    if not len(c):
        return np.zeros((n, 3)), np.zeros((n, 3))
    f = pair_sums(c.i, c.j, c.force, n)
    t = np.zeros((n, 3))
    _, li, lj = lever_arms(c)
    q = np.cross(c.normal, c.T)
    for a in range(3):
        t[:, a] = np.bincount(c.i, -(li * q[:, a]), n) + np.bincount(c.j, -(lj * q[:, a]), n)
    return f, t
