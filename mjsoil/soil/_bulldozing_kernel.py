"""Bulldozing (issue #11 item 3) as one numba kernel: the soil a body
displaces beyond what compaction can take goes to a berm around the contact,
and the berm relaxes to the angle of repose.

Raw arrays in SI units, written in place; the carpet's arrays come packed as
in :func:`mjsoil.soil._carpet_kernel.carpet_region` (``cs``). Owned and
documented by :mod:`mjsoil.soil.bulldozing` (the formulas are there).

Heights here are vertical [m]; the carpet's plastic state (``S``, ``E``) is
along the rest normal ``n``: a slab of normal thickness ``t`` is ``t / n_z``
thick vertically, so moving a vertical height ``a`` shifts a node's rest
level by ``t = a n_z`` along ``n``.

Material is added to (or taken from) a surface node by lowering (raising)
its excavation ``E`` -- the offset of its rest level -- and moving the node
with it, and by shifting the rest offsets of its four neighbour links: the
new material arrives stress-free, no link or anchor changes its force, the
soil's elastic energy is unchanged.

Volume is moved, never made: every height added to a node is taken from
the displaced total or from another node, so the berms hold exactly the
displaced volume (to round-off).
"""
from __future__ import annotations

import math

from .._numba import njit

# bpar: the kernel's constants
B_TAN, B_ITER, B_AREA, B_DX, B_DY, B_RHOG, B_DISPLACE, B_BAND = 0, 1, 2, 3, 4, 5, 6, 7
N_BPAR = 8
# bacc: running totals: volumes [m³], the bodies' work [J]
A_DISPLACED, A_KEPT, A_ERODED, A_WORK, A_DEBT, A_SHEARED, A_SHORT = 0, 1, 2, 3, 4, 5, 6
N_BACC = 7


#: cells of sleeping soil around an active domain that the repose relaxation
#: reaches (a berm of h slumps over h / (tan(repose) dx) cells: 18 mm at 28
#: deg over 1.7 cells of 2 cm)
RING = 3


@njit(forceinline=True)
def _add(u, E, px, py, hx, hy, nrm, top, j, i, a):
    """Add the vertical height ``a`` [m] of material (``a < 0`` takes it
    away) on surface node (top, j, i): its rest level and the node move by
    ``t = a n_z`` along the normal; its neighbour links' rest offsets follow
    (the material arrives stress-free). Returns ``t``."""
    ny = E.shape[1]
    nx = E.shape[2]
    n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
    t = a * n2
    E[top, j, i] -= t
    mx = t * n0; my = t * n1; mz = t * n2
    u[0, top, j, i] += mx; u[1, top, j, i] += my; u[2, top, j, i] += mz
    # a link's offset sits at its first node, extension = second - first - offset
    if i > 0:
        px[top, j, i - 1] += mz; hx[top, j, i - 1] += mx
    if i + 1 < nx:
        px[top, j, i] -= mz; hx[top, j, i] -= mx
    if j > 0:
        py[top, j - 1, i] += mz; hy[top, j - 1, i] += my
    if j + 1 < ny:
        py[top, j, i] -= mz; hy[top, j, i] -= my
    return t


@njit(forceinline=True)
def _room(cap, floor, u, S, E, nrm, top, j, i):
    """Vertical height [m] that may be taken from surface node (top, j, i):
    its layer's soil above the substratum, and no more than lowers the node
    onto the substratum."""
    n2 = nrm[2, j, i]
    r = (cap[top, j, i] - S[top, j, i] - E[top, j, i]) / n2
    r2 = (u[2, top, j, i] - floor[top, j, i]) / (n2 * n2)
    r = r if r < r2 else r2
    return r if r > 0.0 else 0.0


@njit(forceinline=True)
def _past(fc, shadow, j, i, sj, si, j0, j1, i0, i1):
    """Where material leaving node (j, i) by one cell along (sj, si) lands:
    that neighbour if it is in contact, else the first node further along
    outside every footprint (the last node of the domain if none); the
    flattened column index (i for x moves, j for y moves), -1 if the
    neighbour is outside the domain."""
    jj = j + sj
    ii = i + si
    if not (j0 <= jj < j1 and i0 <= ii < i1):
        return -1
    if fc[jj, ii] > 0.0:
        return ii if si != 0 else jj
    while _shaded(shadow, jj, ii) and j0 <= jj + sj < j1 and i0 <= ii + si < i1:
        jj += sj
        ii += si
    return ii if si != 0 else jj


@njit(forceinline=True)
def shear_transport(cs, j0, j1, i0, i1, shadow, seen_x, seen_y, net, bpar, bacc):
    """Shear transport in rows ``j0:j1``, columns ``i0:i1``, once per
    physics step after the soil's substeps.

    ``cs``: the carpet's arrays (:meth:`Carpet.kernel_args`); ``shadow``
    (G, 4) the bodies' footprints (as in :func:`bulldoze_region`); ``seen_x``,
    ``seen_y`` (ny, nx) the surface nodes' in-plane displacement ``u_x``,
    ``u_y`` [m] at the last call (state); ``net`` (ny, nx) a work buffer;
    ``bpar``: the shear band's thickness ``t_b`` [m] at ``B_BAND``, ``dx``,
    ``dy`` [m] (``dy <= 0``: a 2D chain); ``bacc``: running totals [m³] of
    the volume moved (``A_SHEARED``) and of what a node had no soil left to
    give (``A_SHORT``).

    A surface node in contact (its contact force > 0) whose in-plane
    displacement grew in magnitude since the last call by ``du`` along x
    sends the vertical height ``t_b |du| / dx`` of material to its
    neighbour on the side it moved to (likewise along y with ``dy``): the
    band of thickness ``t_b`` under the contact moved by ``du``, and its
    volume ``t_b |du| dy`` crossed the cell face. Where that neighbour is
    out of contact the material leaves the contact: it lands on the first
    node that way outside every body's footprint (thrown out behind a
    slipping wheel, not heaped under its rear arc, which it would lift
    and push). Out of contact nothing moves (the anchor's elastic recovery
    behind a body carries no soil).
    """
    (c, kv_l, kphia_l, preload_l, nrm, cap, floor, u, vel, S, H, E, slip, px, py, hx, hy,
     fext, cn, ck, cc, cpen, cvn, fc, bufc, bufn, lf) = cs
    nl, ny, nx = S.shape
    top = nl - 1
    j0 = max(j0, 0); j1 = min(j1, ny)
    i0 = max(i0, 0); i1 = min(i1, nx)
    band = bpar[B_BAND]
    dx = bpar[B_DX]
    dy = bpar[B_DY]
    area = bpar[B_AREA]
    for j in range(j0, j1):
        for i in range(i0, i1):
            net[j, i] = 0.0
    # 1. what each node in contact sends, and to whom (net heights, applied
    # together below: a node passes on what it receives without its contact
    # seeing the material come and go within the step)
    for j in range(j0, j1):
        for i in range(i0, i1):
            ux = u[0, top, j, i]
            uy = u[1, top, j, i]
            dux = ux - seen_x[j, i]
            duy = uy - seen_y[j, i]
            seen_x[j, i] = ux
            seen_y[j, i] = uy
            if not (fc[j, i] > 0.0 and band > 0.0):
                continue
            # the part of the move that takes the node further from its
            # anchor: the body drags the band with it
            ax = band * abs(dux) / dx if dux * ux > 0.0 else 0.0
            ay = band * abs(duy) / dy if dy > 0.0 and duy * uy > 0.0 else 0.0
            tox = _past(fc, shadow, j, i, 0, 1 if dux > 0.0 else -1, j0, j1, i0, i1)
            toy = _past(fc, shadow, j, i, 1 if duy > 0.0 else -1, 0, j0, j1, i0, i1)
            ax = ax if tox >= 0 else 0.0
            ay = ay if toy >= 0 else 0.0
            want = ax + ay
            if want <= 0.0:
                continue
            room = _room(cap, floor, u, S, E, nrm, top, j, i)
            if want > room:
                bacc[A_SHORT] += (want - room) * area
                sc = room / want
                ax *= sc; ay *= sc
            net[j, i] -= ax + ay
            if ax > 0.0:
                net[j, tox] += ax
            if ay > 0.0:
                net[toy, i] += ay
            bacc[A_SHEARED] += (ax + ay) * area
    # 2. apply the net change of every node at once: its rest level moves
    # (``E``, along the normal), the node follows through its anchor over
    # the next substeps (a node in contact stays pressed on the body)
    for j in range(j0, j1):
        for i in range(i0, i1):
            a = net[j, i]
            if a != 0.0:
                E[top, j, i] -= a * nrm[2, j, i]


@njit
def bulldoze_region(cs, rest_top, j0, j1, i0, i1, shadow, cgeom, bs):
    """Bulldozing in rows ``j0:j1``, columns ``i0:i1`` (an active domain of
    the coupler), once per physics step after the soil's substeps.

    ``cs``: the carpet's arrays (:meth:`Carpet.kernel_args`); ``rest_top``
    (ny, nx) rest height of the surface nodes [m]; ``shadow`` (G, 4) the
    bodies' footprints (rows j0:j1, columns i0:i1 of the soil each geom can
    touch: the coupler's ``grect``); ``cgeom`` (ny, nx) the geom (index in
    the coupler's list) in contact with each node, -1 for none. ``bs = (zc,
    seen_s, added, level, disp, bpar, bacc, gwork)``: ``zc`` (ny, nx)
    compaction capacity of each column [m] (compaction past it displaces);
    ``seen_s`` (ny, nx) the column's total compaction [m] at the last call,
    ``added`` (ny, nx) the vertical height [m] of material bulldozing has
    added to each node so far (< 0: taken away) (state); ``level``, ``disp`` (ny, nx) work buffers; ``bpar`` (:data:`N_BPAR`)
    ``tan`` of the repose angle, erosion sweeps per call, cell area [m²],
    ``dx``, ``dy`` [m] (``dy`` <= 0: a 2D chain, no y links), the soil's
    unit weight ``ρ g`` [N/m³]; ``bacc`` (:data:`N_BACC`) running totals:
    volume moved to berms, volume past the capacity kept (no free surface
    beside the contact to take it), volume moved by the repose relaxation
    [m³], work of the bodies on the displaced soil [J], volume owed [m³]
    (<= 0: columns whose compaction past the capacity fell back, by the
    tension cut-off, took back that much; paid from the next displacement);
    ``gwork`` (G,)
    receives each geom's work [J] of this call (the caller turns it into a
    force and clears it).

    1. Each column's compaction since the last call beyond its capacity
       ``zc`` (``max(0, S - zc)`` now less than at the last call; a fall of
       it, heave by the tension cut-off, is owed back) is displaced (not the
       excavation by shear slip: the carpet's own ``dig`` model); the domain's
       total goes in equal heights to the free boundary of the contact: the
       nodes out of contact beside a node in contact, not lower than the
       mean plastic level of the displacing nodes (so not into the rut
       behind a body).
    2. ``bpar[B_ITER]`` sweeps relax every pair of neighbours out of
       contact whose plastic levels differ by more than ``tan(repose)``
       times their spacing: half the excess flows from the higher to the
       lower (at most what the higher holds), but never into a node under a
       body's footprint: the body fills that space (a rut's walls slump
       once the wheel has passed, not into the rut under its rear arc).

    The body that displaced the material did the work of moving it: lifting
    it from its node's plastic level to the berm's mean level, and sliding
    it (Coulomb friction ``tan φ`` on its weight, ``φ`` the repose angle)
    the horizontal distance from its node to the berm's centroid:
    ``dW = ρ g A a (Δz + tan φ L)`` per node (``a`` its displaced height),
    summed per geom into ``gwork``.
    """
    (c, kv_l, kphia_l, preload_l, nrm, cap, floor, u, vel, S, H, E, slip, px, py, hx, hy,
     fext, cn, ck, cc, cpen, cvn, fc, bufc, bufn, lf) = cs
    zc, seen_s, added, level, disp, bpar, bacc, gwork, seen_x, seen_y = bs
    nl, ny, nx = S.shape
    top = nl - 1
    j0 = max(j0, 0); j1 = min(j1, ny)
    i0 = max(i0, 0); i1 = min(i1, nx)
    area = bpar[B_AREA]
    # --- 0. the shear band a body drags along its contact (slip sinkage)
    if bpar[B_BAND] > 0.0:
        shear_transport(cs, j0, j1, i0, i1, shadow, seen_x, seen_y, level, bpar, bacc)
    displace = bpar[B_DISPLACE] > 0.0
    # --- 1. the displaced material since the last call, and the plastic levels
    vol = 0.0            # vertical height summed over the nodes [m] (x area: volume)
    wlev = 0.0
    wpos = 0.0
    for j in range(j0, j1):
        for i in range(i0, i1):
            st = 0.0
            et = 0.0
            for l in range(nl):
                st += S[l, j, i]
                et += E[l, j, i]
            n2 = nrm[2, j, i]
            lev = rest_top[j, i] - (st + et) / n2
            level[j, i] = lev
            ds = st - seen_s[j, i]
            seen_s[j, i] = st
            d = 0.0
            if ds != 0.0 and displace:
                # the change of the compaction past the capacity, of either sign
                over = st - zc[j, i]
                was = over - ds
                d = (over if over > 0.0 else 0.0) - (was if was > 0.0 else 0.0)
            a = d / n2
            disp[j, i] = a
            vol += a
            if a > 0.0:
                wlev += lev * a
                wpos += a
    # what is owed from earlier calls first
    vol += bacc[A_DEBT] / area
    bacc[A_DEBT] = 0.0
    if vol < 0.0:
        bacc[A_DEBT] = vol * area
    if vol > 0.0 and wpos == 0.0:
        bacc[A_DEBT] = 0.0
        bacc[A_KEPT] += vol * area      # no displacing node here to route it from
    elif vol > 0.0:
        lmean = wlev / wpos
        # the free boundary: out of contact, not rock, beside a node in contact;
        # not lower than the displacing nodes where there is such a node
        n_high = 0
        n_any = 0
        for j in range(j0, j1):
            for i in range(i0, i1):
                if _boundary(ck, floor, top, j, i, j0, j1, i0, i1):
                    n_any += 1
                    n_high += level[j, i] >= lmean
        if n_any == 0:
            bacc[A_KEPT] += vol * area
        else:
            high = n_high > 0
            nb = n_high if high else n_any
            a = vol / nb
            lb = 0.0; jb = 0.0; ib = 0.0
            for j in range(j0, j1):
                for i in range(i0, i1):
                    if (_boundary(ck, floor, top, j, i, j0, j1, i0, i1)
                            and (level[j, i] >= lmean or not high)):
                        _add(u, E, px, py, hx, hy, nrm, top, j, i, a)
                        added[j, i] += a
                        level[j, i] += a
                        lb += level[j, i]; jb += j; ib += i
            lb /= nb; jb /= nb; ib /= nb
            bacc[A_DISPLACED] += vol * area
            # the work of moving it, charged to the geom that pushed it
            tan_r = bpar[B_TAN]
            wscale = bpar[B_RHOG] * area
            dxc = bpar[B_DX]
            dyc = bpar[B_DY] if bpar[B_DY] > 0.0 else 0.0
            for j in range(j0, j1):
                for i in range(i0, i1):
                    an = disp[j, i]
                    g = cgeom[j, i]
                    if an > 0.0 and g >= 0 and g < gwork.shape[0]:
                        ddx = (ib - i) * dxc
                        ddy = (jb - j) * dyc
                        w = wscale * an * ((lb - level[j, i])
                                           + tan_r * math.sqrt(ddx * ddx + ddy * ddy))
                        gwork[g] += w
                        bacc[A_WORK] += w
    # --- 2. the free surface relaxes to the angle of repose, over the domain
    # and a ring of RING cells of the sleeping soil around it: a berm at the
    # domain's border slumps outward too (adding stress-free material to a
    # sleeping node only shifts its rest level), else it stands as a cliff
    tan_r = bpar[B_TAN]
    lim_x = tan_r * bpar[B_DX]
    lim_y = tan_r * bpar[B_DY]
    has_y = bpar[B_DY] > 0.0
    ra = RING if has_y else 0
    ja = max(j0 - ra, 0); jb = min(j1 + ra, ny)
    ia = max(i0 - RING, 0); ib = min(i1 + RING, nx)
    for j in range(ja, jb):
        for i in range(ia, ib):
            if j0 <= j < j1 and i0 <= i < i1:
                continue                        # the domain's levels are set above
            st = 0.0
            et = 0.0
            for l in range(nl):
                st += S[l, j, i]
                et += E[l, j, i]
            level[j, i] = rest_top[j, i] - (st + et) / nrm[2, j, i]
    moved = 0.0
    for _ in range(int(bpar[B_ITER])):
        for j in range(ja, jb):
            for i in range(ia, ib):
                if not _free(ck, floor, top, j, i):
                    continue
                if i + 1 < ib and _free(ck, floor, top, j, i + 1):
                    moved += _relax(cap, floor, u, S, E, px, py, hx, hy, nrm, top, added,
                                    level, shadow, j, i, j, i + 1, lim_x)
                if has_y and j + 1 < jb and _free(ck, floor, top, j + 1, i):
                    moved += _relax(cap, floor, u, S, E, px, py, hx, hy, nrm, top, added,
                                    level, shadow, j, i, j + 1, i, lim_y)
    bacc[A_ERODED] += moved * area


@njit(forceinline=True)
def _free(ck, floor, top, j, i):
    """A free-surface node: out of contact, and soil (not rock)."""
    return not (ck[j, i] > 0.0) and floor[top, j, i] < 0.0


@njit(forceinline=True)
def _boundary(ck, floor, top, j, i, j0, j1, i0, i1):
    """A free node of the domain beside a node in contact."""
    if not _free(ck, floor, top, j, i):
        return False
    return ((i > i0 and ck[j, i - 1] > 0.0) or (i + 1 < i1 and ck[j, i + 1] > 0.0)
            or (j > j0 and ck[j - 1, i] > 0.0) or (j + 1 < j1 and ck[j + 1, i] > 0.0))


@njit(forceinline=True)
def _shaded(shadow, j, i):
    """Node (j, i) lies in a body's footprint."""
    for g in range(shadow.shape[0]):
        if shadow[g, 0] <= j < shadow[g, 1] and shadow[g, 2] <= i < shadow[g, 3]:
            return True
    return False


@njit(forceinline=True)
def _relax(cap, floor, u, S, E, px, py, hx, hy, nrm, top, added, level, shadow, ja, ia, jb, ib,
           lim):
    """Repose relaxation of neighbours a, b whose plastic levels differ by
    more than ``lim`` [m]: half the excess flows from the higher to the
    lower, at most what the higher holds, and not into a body's footprint.
    Returns the height moved [m]."""
    dl = level[ja, ia] - level[jb, ib]
    if dl > lim:
        jg, ig, jr, ir = ja, ia, jb, ib
        d = 0.5 * (dl - lim)
    elif dl < -lim:
        jg, ig, jr, ir = jb, ib, ja, ia
        d = 0.5 * (-dl - lim)
    else:
        return 0.0
    if _shaded(shadow, jr, ir):
        return 0.0
    room = _room(cap, floor, u, S, E, nrm, top, jg, ig)
    d = d if d < room else room
    if d <= 0.0:
        return 0.0
    _add(u, E, px, py, hx, hy, nrm, top, jg, ig, -d)
    _add(u, E, px, py, hx, hy, nrm, top, jr, ir, d)
    added[jg, ig] -= d
    added[jr, ir] += d
    level[jg, ig] -= d
    level[jr, ir] += d
    return d
