"""Kernels of the particle agglomerates (paper §4), on raw arrays in SI units.

Grains are point masses: positions ``pos`` and velocities ``vel`` are
``(n, dim)`` arrays [m], [m/s] with ``dim`` 2 (x, z) or 3 (x, y, z); the last
axis is vertical. Each grain has a kind ``typ[i]``; the law between kinds
``a`` and ``b`` is row ``q = ptab[a, b]`` of the pair tables:

- ``law[q]``: 0 the thresholded visco-elastic collision (repulsive only,
  :func:`mjsoil.soil.laws.threshold_collision`), 1 a cohesive profile (the
  one- or two-minimum curve of Fig. 2a / Fig. 3 through the breakpoints
  ``prof_d[q]``, ``prof_f[q]`` [m], [N], :func:`mjsoil.soil.laws.piecewise_linear`)
  plus the normal viscosity ``zn[q]`` [N s/m] inside the threshold;
- ``kcol[q]`` [N/m]: the collision stiffness (law 0);
- ``mu[q]`` [-], ``gt[q]`` [N s/m], ``kt[q]`` [N/m]: tangential friction,
  capped at Coulomb's ``mu f_n`` with ``f_n`` the compressive part of the
  normal force. With ``kt = 0`` a viscous force ``gt |v_t|`` against the
  relative sliding (no history, creeps under a steady load); with ``kt > 0``
  an elasto-plastic tangential spring (Cundall–Strack): the pair's tangential
  stretch ``xi`` (``hist``, kept per pair across neighbour-list rebuilds)
  grows with the sliding, ``f_t = kt xi + gt v_t``, and slips at the cap —
  real stiction, so a pile keeps its slope.

A pair never interacts beyond ``prof_d[q, -1]`` (the breaking threshold, the
paper's ``S``): that is the variable topology — bonds break and form as
grains move. Every pair force is applied as two exactly opposite forces.
"""
from __future__ import annotations

import math

import numpy as np

from .._numba import NO_REFCOUNT, njit
from ..soil.laws import piecewise_linear, threshold_collision

#: kernel return value when all went well
OK = -1
#: kernel return value asking the caller to rebuild the neighbour list
REBUILD = -2


@njit
def cell_pairs(pos, cutoff, lo, hi, head, nxt, pairs):
    """Pairs ``i < j`` closer than ``cutoff`` [m], found through a cell list.

    Space between ``lo`` and ``hi`` (``(dim,)`` [m]) is cut into cells at least
    ``cutoff`` wide, so a pair can only lie in the same or in adjacent cells;
    grains outside the box are counted in the nearest border cell (still
    exact: clamping never separates two cells further). ``head`` (one per
    cell, ``prod(ncell)`` long) and ``nxt`` (n) are scratch. Writes up to
    ``len(pairs)`` rows of ``pairs`` (k, 2) and returns the number of pairs
    found, which the caller compares with the capacity.
    """
    n, dim = pos.shape
    nc = np.empty(dim, np.int64)
    cs = np.empty(dim)
    total = 1
    for a in range(dim):
        m = int((hi[a] - lo[a]) / cutoff)
        nc[a] = m if m > 1 else 1
        cs[a] = (hi[a] - lo[a]) / nc[a]
        total *= nc[a]
    for c in range(total):
        head[c] = -1
    cell = np.empty((n, 3), np.int64)
    for i in range(n):
        flat = 0
        for a in range(dim):
            c = int(math.floor((pos[i, a] - lo[a]) / cs[a]))
            c = 0 if c < 0 else (nc[a] - 1 if c >= nc[a] else c)
            cell[i, a] = c
            flat = flat * nc[a] + c
        nxt[i] = head[flat]
        head[flat] = i
    cut2 = cutoff * cutoff
    cap = pairs.shape[0]
    count = 0
    n_off = 3 ** dim
    for i in range(n):
        for o in range(n_off):
            flat = 0
            rest = o
            inside = True
            for a in range(dim):
                c = cell[i, a] + rest % 3 - 1
                rest //= 3
                if c < 0 or c >= nc[a]:
                    inside = False
                    break
                flat = flat * nc[a] + c
            if not inside:
                continue
            j = head[flat]
            while j >= 0:
                if j > i:
                    d2 = 0.0
                    for a in range(dim):
                        dx = pos[j, a] - pos[i, a]
                        d2 += dx * dx
                    if d2 < cut2:
                        if count < cap:
                            pairs[count, 0] = i
                            pairs[count, 1] = j
                        count += 1
                j = nxt[j]
    return count


@njit
def carry_history(old_pairs, old_n, old_hist, n, new_pairs, new_n, new_hist):
    """Copy each pair's tangential stretch from the old neighbour list to the
    new one (zero for a new pair). Both lists come from :func:`cell_pairs`,
    which lists pairs grouped by their first grain in increasing order."""
    start = np.zeros(n + 1, np.int64)
    for p in range(old_n):
        start[old_pairs[p, 0] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    dim = new_hist.shape[1]
    for p in range(new_n):
        i = new_pairs[p, 0]
        j = new_pairs[p, 1]
        for a in range(dim):
            new_hist[p, a] = 0.0
        for o in range(start[i], start[i + 1]):
            if old_pairs[o, 1] == j:
                for a in range(dim):
                    new_hist[p, a] = old_hist[o, a]
                break


@njit(inline="always")
def _pair(q, dist, ddot, law, prof_d, prof_f, kcol, zn):
    """Normal force [N] of pair law ``q`` at distance ``dist`` [m] and
    opening speed ``ddot`` [m/s]; > 0 pushes the pair apart."""
    if law[q] == 0:
        return threshold_collision(kcol[q], zn[q], prof_d[q, prof_d.shape[1] - 1], dist, ddot)
    return piecewise_linear(prof_d[q], prof_f[q], dist) - zn[q] * ddot


@njit(inline="always")
def _stick(kt, gt, mu, f, h, dim, vt, nv, xi, out):
    """Elasto-plastic tangential spring: the stretch ``xi`` [m], turned into
    the current tangent plane (normal ``nv``), grows by ``vt h`` (``vt`` the
    tangential sliding speed [m/s]); ``out = kt xi + gt vt`` [N], and where
    it exceeds Coulomb's cap ``mu f`` it slips: ``out`` is scaled to the cap
    and ``xi`` set back to match it. Out of compression (``f <= 0``) the
    contact lets go: ``xi = 0``."""
    if f <= 0.0:
        for a in range(dim):
            xi[a] = 0.0
            out[a] = 0.0
        return
    xn = 0.0
    for a in range(dim):
        xn += xi[a] * nv[a]
    ft2 = 0.0
    for a in range(dim):
        xi[a] += h * vt[a] - xn * nv[a]
        out[a] = kt * xi[a] + gt * vt[a]
        ft2 += out[a] * out[a]
    cap = mu * f
    if ft2 > cap * cap:
        s = cap / math.sqrt(ft2)
        for a in range(dim):
            out[a] *= s
            xi[a] = (out[a] - gt * vt[a]) / kt


@njit(**NO_REFCOUNT)
def pair_forces(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                mu, gt, kt, hist, h, force, dv, nv, tv):
    """Add the pair forces of the first ``npairs`` rows of ``pairs`` to
    ``force`` (n, dim) [N]; each pair's two forces are exactly opposite.
    ``hist`` (>= npairs, dim) [m]: the tangential stretch of each pair, advanced
    by a step of ``h`` [s] where ``kt > 0``. ``dv``, ``nv``, ``tv`` (3,) are
    scratch."""
    dim = pos.shape[1]
    last = prof_d.shape[1] - 1
    for p in range(npairs):
        i = pairs[p, 0]
        j = pairs[p, 1]
        q = ptab[typ[i], typ[j]]
        d2 = 0.0
        for a in range(dim):
            nv[a] = pos[j, a] - pos[i, a]
            d2 += nv[a] * nv[a]
        reach = prof_d[q, last]
        if d2 >= reach * reach or d2 == 0.0:
            for a in range(dim):
                hist[p, a] = 0.0
            continue
        dist = math.sqrt(d2)
        ddot = 0.0
        for a in range(dim):
            nv[a] /= dist
            dv[a] = vel[j, a] - vel[i, a]
            ddot += dv[a] * nv[a]
        f = _pair(q, dist, ddot, law, prof_d, prof_f, kcol, zn)
        # tangential: sliding of j relative to i drags i along and j back
        vt2 = 0.0
        for a in range(dim):
            dv[a] -= ddot * nv[a]
            vt2 += dv[a] * dv[a]
        if kt[q] > 0.0:
            _stick(kt[q], gt[q], mu[q], f, h, dim, dv, nv, hist[p], tv)
        else:
            ft_over_vt = 0.0
            if f > 0.0 and vt2 > 0.0 and gt[q] > 0.0:
                vt = math.sqrt(vt2)
                ft = gt[q] * vt
                cap = mu[q] * f
                if ft > cap:
                    ft = cap
                ft_over_vt = ft / vt
            for a in range(dim):
                tv[a] = ft_over_vt * dv[a]
        for a in range(dim):
            fa = -f * nv[a] + tv[a]      # force on i
            force[i, a] += fa
            force[j, a] -= fa


@njit(**NO_REFCOUNT)
def wall_forces(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                reaction, dv, nv, tv):
    """Add the forces of the rigid floor (``z = lo[-1]``) and side walls
    (``lo[a]``, ``hi[a]`` for the horizontal axes) on each grain: the
    thresholded collision at the grain's radius, with the grain kind's
    stiffness ``kw`` [N/m], viscosity ``zw`` [N s/m] and friction ``muw``,
    ``gtw``, ``ktw`` (the pairs' tangential law, ``whist`` (n, 2 dim, dim)
    [m] the stretch against wall ``2 axis + side``). The walls' reaction is
    added to ``reaction`` (dim,) [N]."""
    n, dim = pos.shape
    for i in range(n):
        t = typ[i]
        for a in range(dim):
            for side in range(2):
                if side == 1 and a == dim - 1:
                    continue                      # the top is open
                if side == 0:
                    gap = pos[i, a] - lo[a]
                    gdot = vel[i, a]
                    sgn = 1.0
                else:
                    gap = hi[a] - pos[i, a]
                    gdot = -vel[i, a]
                    sgn = -1.0
                w = 2 * a + side
                if gap >= rad[i]:
                    for b in range(dim):
                        whist[i, w, b] = 0.0
                    continue
                f = threshold_collision(kw[t], zw[t], rad[i], gap, gdot)
                if f <= 0.0:
                    for b in range(dim):
                        whist[i, w, b] = 0.0
                    continue
                force[i, a] += sgn * f
                reaction[a] -= sgn * f
                if ktw[t] > 0.0:
                    # the wall is still: the sliding is the grain's own velocity, against it
                    for b in range(dim):
                        dv[b] = 0.0 if b == a else -vel[i, b]
                        nv[b] = sgn if b == a else 0.0
                    _stick(ktw[t], gtw[t], muw[t], f, h, dim, dv, nv, whist[i, w], tv)
                    for b in range(dim):
                        force[i, b] += tv[b]
                        reaction[b] -= tv[b]
                    continue
                vt2 = 0.0
                for b in range(dim):
                    if b != a:
                        vt2 += vel[i, b] * vel[i, b]
                if vt2 > 0.0 and gtw[t] > 0.0:
                    vt = math.sqrt(vt2)
                    ft = gtw[t] * vt
                    if ft > muw[t] * f:
                        ft = muw[t] * f
                    for b in range(dim):
                        if b != a:
                            fb = -ft * vel[i, b] / vt
                            force[i, b] += fb
                            reaction[b] -= fb


@njit(**NO_REFCOUNT)
def advance(h, nsub, pos, vel, rad, inv_mass, typ, gravity, f_ext, pairs, npairs,
            ptab, law, prof_d, prof_f, kcol, zn, mu, gt, kt, hist, lo, hi, kw, zw, muw, gtw,
            ktw, whist, ref_pos, half_skin, v_max, force, reaction, done, dv, nv, tv):
    """Up to ``nsub`` symplectic-Euler steps of ``h`` [s]: forces at the
    current positions (pairs, walls, ``f_ext`` [N], gravity ``gravity``
    [m/s^2] on the last axis), then ``v += h F/m`` and ``x += h v``.

    Stops early and returns :data:`REBUILD` once a grain has moved more than
    ``half_skin`` [m] from ``ref_pos`` (where the neighbour list was built),
    since the list is exact only that far; returns the index of a grain faster
    than ``v_max`` [m/s] or non-finite (diverged), else :data:`OK`.
    ``done[0]`` counts the steps taken; ``reaction`` sums the walls'
    reaction over them [N s / h]; ``force`` (n, dim), ``dv``, ``nv``, ``tv``
    (3,) are scratch.
    """
    n, dim = pos.shape
    hs2 = half_skin * half_skin
    v2max = v_max * v_max
    for s in range(nsub):
        for i in range(n):
            for a in range(dim):
                force[i, a] = f_ext[i, a]
            force[i, dim - 1] -= gravity / inv_mass[i]
        pair_forces(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                    mu, gt, kt, hist, h, force, dv, nv, tv)
        wall_forces(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                    reaction, dv, nv, tv)
        moved = False
        for i in range(n):
            v2 = 0.0
            m2 = 0.0
            for a in range(dim):
                vel[i, a] += h * force[i, a] * inv_mass[i]
                pos[i, a] += h * vel[i, a]
                v2 += vel[i, a] * vel[i, a]
                dx = pos[i, a] - ref_pos[i, a]
                m2 += dx * dx
            if not v2 <= v2max:           # also catches nan
                done[0] += s + 1
                return i
            if m2 > hs2:
                moved = True
        if moved:
            done[0] += s + 1
            return REBUILD
    done[0] += nsub
    return OK
