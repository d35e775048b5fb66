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
#: integer type of the neighbour list's grain indices: unsigned, so that the
#: compiled loops index the grains' arrays without numba's wraparound of
#: negative indices (a compare and a select per access), and half the bytes
#: of int64 (measured, same-run A/B: the one-law pair pass 0.87 of its time
#: with int64 indices)
PAIR_DTYPE = np.uint32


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
def _profile(dist, force, d):
    """:func:`mjsoil.soil.laws.piecewise_linear` with the same arithmetic but
    the segment found by counting the breakpoints below ``d`` (compare-and-add,
    no branch to mispredict when a grain sits at a breakpoint such as the rest
    distance). ``d`` is below the breaking threshold ``dist[-1]``."""
    m = dist.shape[0]
    if d <= dist[0]:
        slope = (force[1] - force[0]) / (dist[1] - dist[0])
        return force[0] + slope * (d - dist[0])
    s = 0
    for k in range(1, m - 1):
        s += 1 if d >= dist[k] else 0
    t = (d - dist[s]) / (dist[s + 1] - dist[s])
    return force[s] + t * (force[s + 1] - force[s])


@njit(inline="always")
def _stick(kt, gt, mu, f, h, vx, vy, vz, nx, ny, nz, hist, p, dim):
    """Elasto-plastic tangential spring: the stretch ``xi = hist[p]`` [m],
    turned into the current tangent plane (normal ``n``), grows by ``vt h``
    (``vt`` the tangential sliding speed [m/s]); the force is ``kt xi + gt vt``
    [N], and where it exceeds Coulomb's cap ``mu f`` it slips: the force is
    scaled to the cap and ``xi`` set back to match it. Out of compression
    (``f <= 0``) the contact lets go: ``xi = 0``. Returns the force; in 2D
    (``dim == 2``) the y components are zero and ``hist`` holds (x, z)."""
    z_ = dim - 1
    if f <= 0.0:
        hist[p, 0] = 0.0
        hist[p, z_] = 0.0
        if dim == 3:
            hist[p, 1] = 0.0
        return 0.0, 0.0, 0.0
    xx = hist[p, 0]
    xy = hist[p, 1] if dim == 3 else 0.0
    xz = hist[p, z_]
    xn = xx * nx + xy * ny + xz * nz
    xx += h * vx - xn * nx
    xy += h * vy - xn * ny
    xz += h * vz - xn * nz
    ox = kt * xx + gt * vx
    oy = kt * xy + gt * vy
    oz = kt * xz + gt * vz
    ft2 = ox * ox + oy * oy + oz * oz
    cap = mu * f
    if ft2 > cap * cap:
        s = cap / math.sqrt(ft2)
        ox *= s
        oy *= s
        oz *= s
        xx = (ox - gt * vx) / kt
        xy = (oy - gt * vy) / kt
        xz = (oz - gt * vz) / kt
    hist[p, 0] = xx
    hist[p, z_] = xz
    if dim == 3:
        hist[p, 1] = xy
    return ox, oy, oz


@njit(forceinline=True)
def _pair_loop(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
               mu, gt, kt, hist, h, force, dim):
    """The body of :func:`pair_forces` for the dimension ``dim`` given as a
    constant (inlined by LLVM, which folds the tests on it). Each
    pair's vectors are held in three scalars (y = 0 in 2D, which adds exact
    zeros and leaves the 2D arithmetic as it was), so nothing goes through
    memory but the grains' arrays."""
    z_ = dim - 1
    last = prof_d.shape[1] - 1
    for p in range(npairs):
        i = pairs[p, 0]
        j = pairs[p, 1]
        q = ptab[typ[i], typ[j]]
        nx = pos[j, 0] - pos[i, 0]
        ny = pos[j, 1] - pos[i, 1] if dim == 3 else 0.0
        nz = pos[j, z_] - pos[i, z_]
        d2 = nx * nx + ny * ny + nz * nz
        reach = prof_d[q, last]
        if d2 >= reach * reach or d2 == 0.0:
            hist[p, 0] = 0.0
            hist[p, z_] = 0.0
            if dim == 3:
                hist[p, 1] = 0.0
            continue
        dist = math.sqrt(d2)
        nx /= dist
        ny /= dist
        nz /= dist
        vx = vel[j, 0] - vel[i, 0]
        vy = vel[j, 1] - vel[i, 1] if dim == 3 else 0.0
        vz = vel[j, z_] - vel[i, z_]
        ddot = vx * nx + vy * ny + vz * nz
        if law[q] == 0:
            f = threshold_collision(kcol[q], zn[q], reach, dist, ddot)
        else:
            f = _profile(prof_d[q], prof_f[q], dist) - zn[q] * ddot
        # tangential: sliding of j relative to i drags i along and j back
        vx -= ddot * nx
        vy -= ddot * ny
        vz -= ddot * nz
        if kt[q] > 0.0:
            tx, ty, tz = _stick(kt[q], gt[q], mu[q], f, h, vx, vy, vz, nx, ny, nz, hist, p, dim)
        else:
            # viscous, capped at Coulomb's mu f (zero out of compression); written
            # with min/max rather than branches, the same numbers
            vt2 = vx * vx + vy * vy + vz * vz
            vt = math.sqrt(vt2)
            ft = min(gt[q] * vt, mu[q] * max(f, 0.0))
            r = ft / vt if vt2 > 0.0 else 0.0
            tx = r * vx
            ty = r * vy
            tz = r * vz
        fx = -f * nx + tx      # force on i
        fz = -f * nz + tz
        force[i, 0] += fx
        force[j, 0] -= fx
        if dim == 3:
            fy = -f * ny + ty
            force[i, 1] += fy
            force[j, 1] -= fy
        force[i, z_] += fz
        force[j, z_] -= fz


@njit(**NO_REFCOUNT)
def pair_forces(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                mu, gt, kt, hist, h, force, dv, nv, tv):
    """Add the pair forces of the first ``npairs`` rows of ``pairs`` to
    ``force`` (n, dim) [N]; each pair's two forces are exactly opposite.
    ``hist`` (>= npairs, dim) [m]: the tangential stretch of each pair, advanced
    by a step of ``h`` [s] where ``kt > 0``. ``dv``, ``nv``, ``tv`` (3,) are
    unused (kept for the callers)."""
    if pos.shape[1] == 3:
        _pair_loop(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                   mu, gt, kt, hist, h, force, 3)
    else:
        _pair_loop(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                   mu, gt, kt, hist, h, force, 2)


#: pairs per block of :func:`pair_forces_one_law` (its scratch is ``BLOCK_SCRATCH`` floats)
BLOCK = 64
BLOCK_SCRATCH = 9 * BLOCK


@njit(inline="always")
def _one_law_block(buf, collision, reach, kcol, zn, mu, gt, d0, d1, d2, d3, d4, d5,
                   f0, f1, f2, f3, f4, f5, s0, s1, s2, s3, s4, s5, many):
    """The forces of one block of :data:`BLOCK` pairs under one law, from the
    separations ``buf[0:3 B]`` [m] and relative velocities ``buf[3 B:6 B]``
    [m/s] (x, y, z rows) into ``buf[6 B:9 B]`` [N] (the force on the first
    grain). The law's constants are scalars: breakpoints ``d0``..``d5`` [m]
    (``reach`` the last), forces ``f0``..``f5`` [N] there, ``s0``..``s5``
    [N/m] the slope of the segment that starts there. Every branch of
    :func:`_pair_loop` is a select here (the profile's segment picked by
    comparisons with the breakpoints), so LLVM vectorises the loop; and the
    divider does two operations a pair instead of five: the unit vector is
    the separation times ``1/dist`` and the profile a slope times a
    distance. Same law as :func:`_pair_loop` to round-off (a few ulp). A
    pair out of reach gets exactly zero. Without ``many`` the breakpoints
    from ``d3`` on must equal ``reach`` (no pair in reach is beyond them):
    their selects are left out."""
    for k in range(BLOCK):
        nx = buf[k]
        ny = buf[BLOCK + k]
        nz = buf[2 * BLOCK + k]
        vx = buf[3 * BLOCK + k]
        vy = buf[4 * BLOCK + k]
        vz = buf[5 * BLOCK + k]
        d2_ = nx * nx + ny * ny + nz * nz
        live = d2_ < reach * reach and d2_ != 0.0
        dist = math.sqrt(d2_)
        inv = 1.0 / dist
        nx *= inv
        ny *= inv
        nz *= inv
        ddot = vx * nx + vy * ny + vz * nz
        if collision:
            f = kcol * (reach - dist) - zn * ddot
            f = f if f > 0.0 else 0.0
        else:
            # the segment [a_d, next breakpoint) holding dist; below d0 the
            # first segment's slope goes on (the hard core)
            c = dist >= d1
            a_d = d1 if c else d0
            a_f = f1 if c else f0
            a_s = s1 if c else s0
            c = dist >= d2
            a_d = d2 if c else a_d
            a_f = f2 if c else a_f
            a_s = s2 if c else a_s
            if many:
                c = dist >= d3
                a_d = d3 if c else a_d
                a_f = f3 if c else a_f
                a_s = s3 if c else a_s
                c = dist >= d4
                a_d = d4 if c else a_d
                a_f = f4 if c else a_f
                a_s = s4 if c else a_s
                c = dist >= d5
                a_d = d5 if c else a_d
                a_f = f5 if c else a_f
                a_s = s5 if c else a_s
            f = a_f + a_s * (dist - a_d) - zn * ddot
        vx -= ddot * nx
        vy -= ddot * ny
        vz -= ddot * nz
        vt2 = vx * vx + vy * vy + vz * vz
        vt = math.sqrt(vt2)
        ft = min(gt * vt, mu * max(f, 0.0))
        r = ft / vt if vt2 > 0.0 else 0.0
        fx = -f * nx + r * vx
        fy = -f * ny + r * vy
        fz = -f * nz + r * vz
        buf[6 * BLOCK + k] = fx if live else 0.0
        buf[7 * BLOCK + k] = fy if live else 0.0
        buf[8 * BLOCK + k] = fz if live else 0.0


@njit(inline="always")
def _slope(prof_d, prof_f, s):
    """Slope [N/m] of segment ``s`` of law 0's profile (0 where it has no length)."""
    w = prof_d[0, s + 1] - prof_d[0, s]
    return (prof_f[0, s + 1] - prof_f[0, s]) / w if w > 0.0 else 0.0


@njit(**NO_REFCOUNT)
def pair_forces_one_law(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt,
                        buf, force):
    """:func:`pair_forces` where every pair follows law 0 of the tables (one
    grain kind) and the tangential law is history-free (``kt[0] = 0``): the
    same forces to round-off, in blocks of :data:`BLOCK` pairs gathered into
    ``buf`` (``BLOCK_SCRATCH`` floats), computed by the vectorised
    :func:`_one_law_block` and scattered back in the pairs' order (so each
    grain sums its forces in the same order as :func:`pair_forces`). The
    pairs must be grouped by their first grain in increasing order, second
    grain above the first (as :func:`cell_pairs` lists them). The
    profile must have 7 breakpoints (:data:`mjsoil.grains.params.N_BREAKPOINTS`).

    The dimension and whether the profile has more than three segments
    before the threshold (the two-minimum one; the others repeat the
    threshold from the fourth breakpoint on, where no pair in reach gets)
    are constants of the compiled loop, one copy each: the tests on them
    fold away, as do the selects of the segments no pair reaches (the same
    bits as testing them, but for a pair in reach whose distance rounds to
    the threshold itself: it then takes the last segment's end, zero to
    round-off, instead of the zero-length segment's exact zero)."""
    many = prof_d[0, 3] < prof_d[0, 6]
    if pos.shape[1] == 3:
        if many:
            _one_law_pass(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt, buf,
                          force, 3, True)
        else:
            _one_law_pass(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt, buf,
                          force, 3, False)
    else:
        if many:
            _one_law_pass(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt, buf,
                          force, 2, True)
        else:
            _one_law_pass(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt, buf,
                          force, 2, False)


@njit(forceinline=True)
def _one_law_pass(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu, gt, buf, force,
                  dim, many):
    """The body of :func:`pair_forces_one_law` for ``dim`` and ``many``
    given as constants (inlined into it by LLVM, which folds them)."""
    z_ = dim - 1
    d0, d1, d2, d3 = prof_d[0, 0], prof_d[0, 1], prof_d[0, 2], prof_d[0, 3]
    d4, d5, reach = prof_d[0, 4], prof_d[0, 5], prof_d[0, 6]
    f0, f1, f2, f3 = prof_f[0, 0], prof_f[0, 1], prof_f[0, 2], prof_f[0, 3]
    f4, f5 = prof_f[0, 4], prof_f[0, 5]
    s0, s1, s2 = _slope(prof_d, prof_f, 0), _slope(prof_d, prof_f, 1), _slope(prof_d, prof_f, 2)
    s3, s4, s5 = _slope(prof_d, prof_f, 3), _slope(prof_d, prof_f, 4), _slope(prof_d, prof_f, 5)
    collision = law[0] == 0
    if npairs == 0:
        return
    # the pairs come grouped by their first grain i, in increasing order, each
    # with j > i (:func:`cell_pairs`): grain i's position and velocity are read
    # once per group and its force summed in registers, written back when the
    # group ends (grain i gets no force as a second grain meanwhile, so the sum
    # runs in the same order as in :func:`pair_forces`)
    gi = -1
    px = py = pz = ux = uy = uz = 0.0
    ci = pairs[0, 0]
    ax = force[ci, 0]
    ay = force[ci, 1] if dim == 3 else 0.0
    az = force[ci, z_]
    for s in range(0, npairs, BLOCK):
        nb = min(BLOCK, npairs - s)
        for k in range(nb):
            i = pairs[s + k, 0]
            j = pairs[s + k, 1]
            if i != gi:
                gi = i
                px = pos[i, 0]
                py = pos[i, 1] if dim == 3 else 0.0
                pz = pos[i, z_]
                ux = vel[i, 0]
                uy = vel[i, 1] if dim == 3 else 0.0
                uz = vel[i, z_]
            buf[k] = pos[j, 0] - px
            buf[BLOCK + k] = pos[j, 1] - py if dim == 3 else 0.0
            buf[2 * BLOCK + k] = pos[j, z_] - pz
            buf[3 * BLOCK + k] = vel[j, 0] - ux
            buf[4 * BLOCK + k] = vel[j, 1] - uy if dim == 3 else 0.0
            buf[5 * BLOCK + k] = vel[j, z_] - uz
        for k in range(nb, BLOCK):            # padding: a pair out of reach
            for r in range(6):
                buf[r * BLOCK + k] = 0.0
        _one_law_block(buf, collision, reach, kcol[0], zn[0], mu[0], gt[0],
                       d0, d1, d2, d3, d4, d5, f0, f1, f2, f3, f4, f5, s0, s1, s2, s3, s4, s5,
                       many)
        for k in range(nb):
            i = pairs[s + k, 0]
            j = pairs[s + k, 1]
            if i != ci:
                force[ci, 0] = ax
                if dim == 3:
                    force[ci, 1] = ay
                force[ci, z_] = az
                ci = i
                ax = force[i, 0]
                ay = force[i, 1] if dim == 3 else 0.0
                az = force[i, z_]
            fx = buf[6 * BLOCK + k]
            fz = buf[8 * BLOCK + k]
            ax += fx
            force[j, 0] -= fx
            if dim == 3:
                fy = buf[7 * BLOCK + k]
                ay += fy
                force[j, 1] -= fy
            az += fz
            force[j, z_] -= fz
    force[ci, 0] = ax
    if dim == 3:
        force[ci, 1] = ay
    force[ci, z_] = az


@njit(**NO_REFCOUNT)
def wall_forces(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                reaction, idx, nidx):
    """Add the forces of the rigid floor (``z = lo[-1]``) and side walls
    (``lo[a]``, ``hi[a]`` for the horizontal axes) on each grain: the
    thresholded collision at the grain's radius, with the grain kind's
    stiffness ``kw`` [N/m], viscosity ``zw`` [N s/m] and friction ``muw``,
    ``gtw``, ``ktw`` (the pairs' tangential law, ``whist`` (n, 2 dim, dim)
    [m] the stretch against wall ``2 axis + side``). The walls' reaction is
    added to ``reaction`` (dim,) [N]. Only the grains ``idx[:nidx]`` (in
    increasing order) are visited: the others must touch no wall (and have
    no stretch against one); :meth:`Agglomerate.rebuild` lists the grains
    near a wall, the only ones that can touch one before the next rebuild."""
    if pos.shape[1] == 3:
        _wall_loop(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                   reaction, idx, nidx, 3)
    else:
        _wall_loop(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                   reaction, idx, nidx, 2)


@njit(forceinline=True)
def _wall_loop(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
               reaction, idx, nidx, dim):
    """The body of :func:`wall_forces` for the dimension ``dim`` given as a
    constant (inlined by LLVM, which unrolls the loops over the axes)."""
    for m in range(nidx):
        i = idx[m]
        t = typ[i]
        if ktw[t] == 0.0:
            # most grains touch no wall: one test for all of them (without the
            # tangential spring there is no stretch to reset either)
            gap = pos[i, dim - 1] - lo[dim - 1]
            for a in range(dim - 1):
                gap = min(gap, pos[i, a] - lo[a], hi[a] - pos[i, a])
            if gap >= rad[i]:
                continue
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
                    if ktw[t] > 0.0:          # (without the spring the stretch stays 0)
                        for b in range(dim):
                            whist[i, w, b] = 0.0
                    continue
                f = threshold_collision(kw[t], zw[t], rad[i], gap, gdot)
                if f <= 0.0:
                    if ktw[t] > 0.0:
                        for b in range(dim):
                            whist[i, w, b] = 0.0
                    continue
                force[i, a] += sgn * f
                reaction[a] -= sgn * f
                if ktw[t] > 0.0:
                    # the wall is still: the sliding is the grain's own velocity, against it
                    # (components x, y, z; y = 0 in 2D, axis a the wall's normal)
                    ax = 0 if a == 0 else (2 if a == dim - 1 else 1)
                    vx = 0.0 if ax == 0 else -vel[i, 0]
                    vy = 0.0 if (ax == 1 or dim == 2) else -vel[i, 1]
                    vz = 0.0 if ax == 2 else -vel[i, dim - 1]
                    nx = sgn if ax == 0 else 0.0
                    ny = sgn if ax == 1 else 0.0
                    nz = sgn if ax == 2 else 0.0
                    tx, ty, tz = _stick(ktw[t], gtw[t], muw[t], f, h, vx, vy, vz, nx, ny, nz,
                                        whist[i], w, dim)
                    force[i, 0] += tx
                    reaction[0] -= tx
                    if dim == 3:
                        force[i, 1] += ty
                        reaction[1] -= ty
                    force[i, dim - 1] += tz
                    reaction[dim - 1] -= tz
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


@njit(forceinline=True)
def _update(h, pos, vel, inv_mass, gravity, f_ext, ref_pos, hs2, v2max, force, dim):
    """The symplectic-Euler update of every grain from ``force`` (:func:`advance`),
    ``force`` set to the next substep's ``f_ext`` and weight in the same pass;
    ``dim`` a constant (inlined by LLVM, the loop over the axes unrolled).
    Returns the first grain faster than ``sqrt(v2max)`` or non-finite, else
    :data:`REBUILD` if a grain is more than ``sqrt(hs2)`` from ``ref_pos``,
    else :data:`OK`."""
    moved = False
    for i in range(pos.shape[0]):
        v2 = 0.0
        m2 = 0.0
        for a in range(dim):
            vel[i, a] += h * force[i, a] * inv_mass[i]
            pos[i, a] += h * vel[i, a]
            v2 += vel[i, a] * vel[i, a]
            dx = pos[i, a] - ref_pos[i, a]
            m2 += dx * dx
            force[i, a] = f_ext[i, a]     # the next substep's, in the same pass
        force[i, dim - 1] -= gravity / inv_mass[i]
        if not v2 <= v2max:           # also catches nan
            return i
        if m2 > hs2:
            moved = True
    return REBUILD if moved else OK


@njit(**NO_REFCOUNT)
def advance(h, nsub, pos, vel, rad, inv_mass, typ, gravity, f_ext, pairs, npairs,
            ptab, law, prof_d, prof_f, kcol, zn, mu, gt, kt, hist, lo, hi, kw, zw, muw, gtw,
            ktw, whist, wall_idx, n_wall, ref_pos, half_skin, v_max, force, reaction, done,
            buf):
    """Up to ``nsub`` symplectic-Euler steps of ``h`` [s]: forces at the
    current positions (pairs, walls, ``f_ext`` [N], gravity ``gravity``
    [m/s^2] on the last axis), then ``v += h F/m`` and ``x += h v``.

    Stops early and returns :data:`REBUILD` once a grain has moved more than
    ``half_skin`` [m] from ``ref_pos`` (where the neighbour list was built),
    since the list is exact only that far; returns the index of a grain faster
    than ``v_max`` [m/s] or non-finite (diverged), else :data:`OK`.
    ``done[0]`` counts the steps taken; ``reaction`` sums the walls'
    reaction over them [N s / h]; ``force`` (n, dim) and ``buf``
    (:data:`BLOCK_SCRATCH`,) are scratch; the walls act on the grains
    ``wall_idx[:n_wall]`` (:func:`wall_forces`). One grain kind with the history-free
    tangential law (the agglomerates 2b and 3) takes the vectorised
    :func:`pair_forces_one_law`, any other :func:`pair_forces`: the same
    forces to round-off.
    """
    n, dim = pos.shape
    hs2 = half_skin * half_skin
    v2max = v_max * v_max
    one_law = ptab.size == 1 and kt[0] == 0.0 and prof_d.shape[1] == 7
    for i in range(n):
        for a in range(dim):
            force[i, a] = f_ext[i, a]
        force[i, dim - 1] -= gravity / inv_mass[i]
    for s in range(nsub):
        if one_law:
            pair_forces_one_law(pos, vel, pairs, npairs, law, prof_d, prof_f, kcol, zn, mu,
                                gt, buf, force)
        else:
            pair_forces(pos, vel, typ, pairs, npairs, ptab, law, prof_d, prof_f, kcol, zn,
                        mu, gt, kt, hist, h, force, buf, buf, buf)
        wall_forces(pos, vel, rad, typ, lo, hi, kw, zw, muw, gtw, ktw, whist, h, force,
                    reaction, wall_idx, n_wall)
        if dim == 3:
            r = _update(h, pos, vel, inv_mass, gravity, f_ext, ref_pos, hs2, v2max, force, 3)
        else:
            r = _update(h, pos, vel, inv_mass, gravity, f_ext, ref_pos, hs2, v2max, force, 2)
        if r != OK:
            done[0] += s + 1
            return r
    done[0] += nsub
    return OK
