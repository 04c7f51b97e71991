"""Verlet pair list from a cell list, valid in a deforming periodic box.

Pairs ``(i, j)`` with ``i < j`` are built sorted by the key ``i * n + j``; the
time loop then stores them in traversal order (:func:`traversal_order`), with
per-pair history arrays kept aligned.  A rebuild maps the old history onto
the new list by a linear merge of the two key-sorted lists, so the tangential
history survives rebuilds exactly.

The list holds every pair closer than ``R_i + R_j + skin``.  It must be rebuilt
once a grain may have moved by more than half the skin, counting the affine
motion of the cell since the build (checked after every step by
:func:`beadpack.engine.dynamics.advance_steps`).

The cell grid has cells at least as wide as the largest cutoff, and at most
:data:`MAX_CELLS_PER_GRAIN` cells per grain (a dilute gas or a huge box gets
wider cells); the list does not depend on the grid, since it is sorted by key.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.engine.geometry import min_image
from beadpack.engine.pair_kernel import chunk_bounds

#: the most cells of the neighbour grid per grain (denser packings have about one cell per grain)
MAX_CELLS_PER_GRAIN = 8


@nb.njit(cache=True)
def _axis_neighbours(nc):
    if nc >= 3:
        out = np.empty((nc, 3), np.int64)
        for c in range(nc):
            out[c, 0] = (c - 1) % nc
            out[c, 1] = c
            out[c, 2] = (c + 1) % nc
    else:
        out = np.empty((nc, nc), np.int64)
        for c in range(nc):
            for e in range(nc):
                out[c, e] = e
    return out


@nb.njit(cache=True)
def _build_pairs(pos, radius, L, cutoff_extra, ncell):
    n = pos.shape[0]
    nc0, nc1, nc2 = ncell[0], ncell[1], ncell[2]
    ntot = nc0 * nc1 * nc2
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ntot + 1, np.int64)
    for p in range(n):
        c0 = int(pos[p, 0] / L[0] * nc0) % nc0
        c1 = int(pos[p, 1] / L[1] * nc1) % nc1
        c2 = int(pos[p, 2] / L[2] * nc2) % nc2
        c = (c0 * nc1 + c1) * nc2 + c2
        cell_of[p] = c
        counts[c + 1] += 1
    for c in range(ntot):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    order = np.empty(n, np.int64)
    for p in range(n):
        c = cell_of[p]
        order[fill[c]] = p
        fill[c] += 1
    cap = 16 * n + 64
    pi = np.empty(cap, np.int32)
    pj = np.empty(cap, np.int32)
    m = 0
    # neighbour cells per axis; with fewer than 3 cells every cell is a neighbour
    nb0 = _axis_neighbours(nc0)
    nb1 = _axis_neighbours(nc1)
    nb2 = _axis_neighbours(nc2)
    for c0 in range(nc0):
        for c1 in range(nc1):
            for c2 in range(nc2):
                c = (c0 * nc1 + c1) * nc2 + c2
                for a0 in range(nb0.shape[1]):
                    e0 = nb0[c0, a0]
                    for a1 in range(nb1.shape[1]):
                        e1 = nb1[c1, a1]
                        for a2 in range(nb2.shape[1]):
                            e2 = nb2[c2, a2]
                            e = (e0 * nc1 + e1) * nc2 + e2
                            if e < c:
                                continue
                            for a in range(counts[c], counts[c + 1]):
                                p = order[a]
                                bstart = counts[e]
                                if e == c:
                                    bstart = a + 1
                                for b in range(bstart, counts[e + 1]):
                                    q = order[b]
                                    dx = min_image(pos[q, 0] - pos[p, 0], L[0])
                                    dy = min_image(pos[q, 1] - pos[p, 1], L[1])
                                    dz = min_image(pos[q, 2] - pos[p, 2], L[2])
                                    rc = radius[p] + radius[q] + cutoff_extra
                                    if dx * dx + dy * dy + dz * dz < rc * rc:
                                        if m >= cap:
                                            ncap = cap * 2
                                            npi = np.empty(ncap, np.int32)
                                            npj = np.empty(ncap, np.int32)
                                            npi[:m] = pi[:m]
                                            npj[:m] = pj[:m]
                                            pi = npi
                                            pj = npj
                                            cap = ncap
                                        if p < q:
                                            pi[m] = p
                                            pj[m] = q
                                        else:
                                            pi[m] = q
                                            pj[m] = p
                                        m += 1
    keys = pi[:m].astype(np.int64) * n + pj[:m].astype(np.int64)
    idx = np.argsort(keys, kind="mergesort")
    return pi[:m][idx].copy(), pj[:m][idx].copy()


def cell_grid(L: np.ndarray, width: float, n: int) -> np.ndarray:
    """Cells per axis of the neighbour grid: cells at least ``width`` wide, at most
    ``MAX_CELLS_PER_GRAIN · n`` of them (at least 27), so that a huge box needs no huge grid."""
    nc = np.maximum(np.floor(np.asarray(L, dtype=np.float64) / width), 1.0)
    cap = max(MAX_CELLS_PER_GRAIN * int(n), 27)
    total = float(np.prod(nc))
    if total > cap:
        # shrink every axis by the same factor, then the largest until the grid fits
        nc = np.maximum(np.floor(nc / (total / cap) ** (1.0 / 3.0)), 1.0)
        while float(np.prod(nc)) > cap:
            a = int(np.argmax(nc))
            nc[a] = max(math.floor(0.5 * nc[a]), 1.0)
    return nc.astype(np.int64)


def build_pairs(pos: np.ndarray, radius: np.ndarray, L: np.ndarray, skin: float):
    """All pairs with centre distance < R_i + R_j + skin, sorted by key.

    ``pos`` must lie in the cell [0, L] (a wrapped state, as :func:`beadpack.engine.geometry.min_image`
    assumes).
    """
    L = np.asarray(L, dtype=np.float64)
    if not np.isfinite(L).all() or not np.all(L > 0):
        raise ParameterError(f"cell lengths L = {L.tolist()} must be finite and > 0")
    rmax = float(radius.max())
    width = 2.0 * rmax + skin
    if np.any(L < 2.0 * width):
        # minimum image is only valid while the cutoff is below half the cell
        if np.any(L <= 2.0 * (2.0 * rmax + skin)):
            raise ValueError(f"cell lengths {L.tolist()} are too small for diameter {2 * rmax:g} plus skin {skin:g}")
    return _build_pairs(pos, radius, L, skin, cell_grid(L, width, pos.shape[0]))


def remap_history(old_i, old_j, old_tang, old_hprev, new_i, new_j, n):
    """Carry per-pair history from the old list to the new, key-sorted one.

    The old list may be in traversal order (:func:`traversal_order`); it is
    put back in key order first, then merged.
    """
    keys = old_i.astype(np.int64) * n + old_j.astype(np.int64)
    if keys.size > 1 and np.any(keys[1:] < keys[:-1]):
        o = np.argsort(keys, kind="stable")
        old_i, old_j, old_tang, old_hprev = old_i[o], old_j[o], old_tang[o], old_hprev[o]
    return _merge_history(old_i, old_j, np.ascontiguousarray(old_tang), np.ascontiguousarray(old_hprev), new_i,
                          new_j, n)  # fmt: skip


def traversal_order(h_prev: np.ndarray, nblock: int) -> np.ndarray:
    """Order in which the pair kernel visits a key-sorted list: touching pairs first.

    The list is cut into ``nblock`` key-ordered blocks (one per thread chunk,
    :func:`beadpack.engine.pair_kernel.chunk_bounds`); inside each block the pairs in
    contact (``h_prev > 0``) come first, each group still in key order.  The
    kernel's "in contact?" branch is then predictable, which makes a step
    about 13 % faster than in key order, where a third of the pairs, at random, are not in
    contact.  The order is stored with the list, so a restart is exact.
    """
    m = h_prev.shape[0]
    b = chunk_bounds(m, nblock)
    parts = []
    for lo, hi in zip(b[:-1], b[1:], strict=True):
        parts.append(lo + np.argsort(~(h_prev[lo:hi] > 0.0), kind="stable"))
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def fits_blocks(pair_i: np.ndarray, pair_j: np.ndarray, n: int, nblock: int) -> bool:
    """Whether a stored list is in a traversal order of ``nblock`` blocks (:func:`traversal_order`): block ``c``
    of :func:`~beadpack.engine.pair_kernel.chunk_bounds` holds the ``c``-th slice of the key-sorted list.

    A list that a run with another chunk count left is in general not: a one-block order puts every contact
    first, so the first of two chunks gets most of the contacts and its thread does most of the work
    (a 4000-grain state saved by a one-thread run, 8903 against 3580 contacts; docs/model.md).
    """
    if nblock <= 1 or pair_i.shape[0] == 0:
        return True
    keys = pair_i.astype(np.int64) * n + pair_j
    b = chunk_bounds(keys.shape[0], nblock)
    ends = [(keys[lo:hi].min(), keys[lo:hi].max()) for lo, hi in zip(b[:-1], b[1:], strict=True) if hi > lo]
    return all(ends[c][1] < ends[c + 1][0] for c in range(len(ends) - 1))


def reorder_for_blocks(pair_i: np.ndarray, pair_j: np.ndarray, h_prev: np.ndarray, n: int, nblock: int) -> np.ndarray:
    """The permutation that puts a stored list in the traversal order of ``nblock`` blocks, by the contacts of
    ``h_prev`` (the list's pairs and history are unchanged, only their order)."""
    keys = pair_i.astype(np.int64) * n + pair_j
    by_key = np.argsort(keys, kind="stable")
    return by_key[traversal_order(h_prev[by_key], nblock)]


@nb.njit(cache=True)
def _merge_history(old_i, old_j, old_tang, old_hprev, new_i, new_j, n):
    """Merge of two key-sorted lists: the new list takes the old history of its pairs."""
    m_new = new_i.shape[0]
    tang = np.zeros((m_new, 3))
    hprev = np.zeros(m_new)
    a = 0
    m_old = old_i.shape[0]
    for b in range(m_new):
        kb = np.int64(new_i[b]) * n + new_j[b]
        while a < m_old and np.int64(old_i[a]) * n + old_j[a] < kb:
            a += 1
        if a < m_old and np.int64(old_i[a]) * n + old_j[a] == kb:
            tang[b, 0] = old_tang[a, 0]
            tang[b, 1] = old_tang[a, 1]
            tang[b, 2] = old_tang[a, 2]
            hprev[b] = old_hprev[a]
    return tang, hprev
