"""The plastic-carpet time step (paper §5.2), as one numba kernel.

Raw arrays in SI units, written in place. Layout: every node array is
``(nl, ny, nx)`` (layer, row along y, column along x); layer ``nl-1`` is the
surface. Constants come packed in ``c`` (indices ``C_*`` below) so that the
signature stays readable.

One step (symplectic Euler, equivalent to the Störmer–Verlet scheme of
Cordis-Anima, with the anchor viscosities integrated implicitly):

1. neighbour links of a row (x-links, and y-links to the next row):
   vertical elasto-plastic "edge shear" whose threshold hardens with the
   compaction of its two ends (Bekker's ``k_c/b`` term), plus an in-plane
   elasto-plastic cohesion link; forces are exactly opposite on the pair;
2. each node's link to its parent (the fixed anchor for layer 0, the node
   below otherwise): compression along the terrain normal with hardening and
   the substratum as the end of compaction; shear in the tangent plane,
   capped by Mohr–Coulomb ``c + σ tan φ``; plastic shear slip is material
   flowing past the grid point, so the node stays within elastic reach of
   its anchor and the slip lowers the surface by ``dig`` per metre;
3. integrate: explicit forces, the contact, the anchors' implicit
   viscosity, the substratum.

Rows are processed in order; link forces go through row buffers only (the
y-links' reactions wait in one for the next row), so the step reads each
state array once and writes only what changes.

Speed. Elastic links and anchors are the common case. Each row is a few
branch-free loops over its columns that vectorise: they handle the elastic
links and nodes and count the others, which a scalar fix-up then redoes
exactly (hardening, tension cut-off, slip, excavation), only where they
are. Plastic offsets and compaction are written only where they change.
The kernel's arrays are declared non-overlapping (:class:`_NoAlias`), so
the loops vectorise without run-time overlap checks between the arrays:
a row costs little set-up, and the narrow domains around a wheel vectorise
too. The kernel checks once that the arrays' shapes agree: the loops then
compute one row offset for all of them, not one per array (thirty offsets
do not fit in registers; their spills and reloads were most of a narrow
row's cost). Arrays are indexed in place; helpers take and return scalars
and are inlined. The kernel is one compiled function with one exit, so that numba's
reference counts on its thirty arrays are pruned: called from another numba
function (the MuJoCo coupler) a step costs tens of nanoseconds plus its
work. On flat ground (``C_FLAT``) the parent links read no normals, and a
node's ``floor`` tells rock without its capacity: less memory traffic.
"""
from __future__ import annotations

import math

import numpy as np

try:    # numba's pipeline classes (public since 0.49, but not a stable API)
    from numba.core.compiler import CompilerBase, DefaultPassBuilder
except ImportError:        # pragma: no cover - a numba without them: plain pipeline
    CompilerBase = DefaultPassBuilder = None

from .._numba import njit

# packed constants
C_MASS, C_AREA, C_G, C_KH, C_COHA, C_TANPHI, C_TENSA = 0, 1, 2, 3, 4, 5, 6
C_GX, C_GY, C_CAPX, C_CAPY, C_DX, C_DY = 7, 8, 9, 10, 11, 12
C_KPX, C_KPY, C_HCAPX, C_HCAPY = 13, 14, 15, 16
C_GAMV, C_GAMH, C_DIG, C_N, C_S0, C_EXPO, C_VMAX = 17, 18, 19, 20, 21, 22, 23
C_FLAT = 24       # 1 if every rest normal is (0, 0, 1): flat ground, no normals to read
N_CONST = 25

#: [m] shear slip after which a column counts as failed (loosened, flowing
#: with the soil around it): the contact's confinement no longer holds it
LOOSE_SLIP = 0.01

#: carpet_region's answer when its arrays' shapes do not match (nothing stepped)
BAD_SHAPES = -2

# mark of a node whose parent link yields or slips, in the row buffer of
# normal damping factors (which are positive, or negated by the fix-up)
_PLASTIC = -1.0

# fast math, but NaN and inf keep their IEEE meaning: the divergence check
# relies on them
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# column indices are unsigned: numba then skips its negative-index
# wrap-around, and loops over a column range vectorise
_U1 = np.uint64(1)


if CompilerBase is not None:
    class _NoAlias(CompilerBase):
        """numba's nopython pipeline, with the kernel's array arguments marked
        ``noalias`` (distinct arrays never overlap: true of the carpet's, each
        its own allocation). The compiler then vectorises the row loops without
        run-time overlap checks between every pair of arrays a loop writes and
        reads, which cost more per row than a narrow row's whole work."""

        def define_pipelines(self):
            self.state.flags.noalias = True
            return [DefaultPassBuilder.define_nopython_pipeline(self.state)]

    _PIPELINE = dict(pipeline_class=_NoAlias)
else:                      # pragma: no cover - same results, slower rows
    _PIPELINE = {}


# The helpers take and return scalars; each is compiled once with the
# kernel's fast math and always inlined by LLVM (inlining them in numba's
# own IR instead costs more compile time).
@njit(fastmath=_FASTMATH, forceinline=True)
def _hvar(s, n, s0, expo):
    """Hardening variable H(S): S^n (power law) or exp(S/s0)-1 (exponential)."""
    if s <= 0.0:
        return 0.0
    if expo:
        return math.expm1(s / s0)
    # exp(n ln S), not S ** n: the same within 7e-15 relative (S from 1e-9 to
    # 2 m, the presets' n), and cheaper (the C library's pow handles every
    # case of its two arguments): bench/bench_car.py's car, 330 of these a step
    return math.exp(n * math.log(s))


@njit(fastmath=_FASTMATH, forceinline=True)
def _clip(f, cap):
    """Ideal elasto-plastic force: the elastic ``f`` capped at ``±cap``."""
    f = cap if f > cap else f
    return -cap if f < -cap else f


@njit(fastmath=_FASTMATH, forceinline=True)
def _link(dz, p, ha, hb, dvz, dd, q, k):
    """A neighbour link between two nodes, from their differences (second
    minus first) of ``uz`` (``dz``), ``vz`` and in-plane displacement, its
    plastic offsets ``p`` and ``q``, and its ends' hardening ``ha``, ``hb``:
    the vertical edge shear, capped by the harder end (plus damping), and
    the in-plane cohesion force on the second node (their opposite on the
    first), and how many of the two yield (0-2)."""
    g, capg, kp, hcap, cd = k
    fe0 = g * (dz - p)
    fcap = capg * (ha if ha > hb else hb)
    fp0 = kp * (dd - q)
    nyield = (not (abs(fe0) <= fcap)) + (not (abs(fp0) <= hcap))
    return _clip(fe0, fcap) + cd * dvz, _clip(fp0, hcap), nyield


@njit(fastmath=_FASTMATH, forceinline=True)
def _link_offsets(dz, p, ha, hb, dd, q, k, inv_g, inv_kp):
    """The link's plastic offsets after the step: they follow the yielding
    parts (and a part of zero stiffness, which keeps none)."""
    g, capg, kp, hcap, cd = k
    fe0 = g * (dz - p)
    fcap = capg * (ha if ha > hb else hb)
    fp0 = kp * (dd - q)
    if inv_g == 0.0 or not (abs(fe0) <= fcap):
        p = dz - _clip(fe0, fcap) * inv_g
    if inv_kp == 0.0 or not (abs(fp0) <= hcap):
        q = dd - _clip(fp0, hcap) * inv_kp
    return p, q


@njit(fastmath=_FASTMATH, forceinline=True)
def _follow_flow(px, py, hx, hy, l, j, i, j0, j1, i0, i1, dx, dy, dz):
    """Node (l, j, i) goes back by (dx, dy, dz) to its anchor's yield surface
    while the material it carried flows on (Mohr–Coulomb slip): shift the
    rest offsets of its four neighbour links (vertical edge shear ``px, py``
    on uz, in-plane ``hx, hy``) so that each link keeps the extension it has
    with the material where it went. A link's offset sits at its first node:
    (i-1, i) at i-1 (this node second: extension - d), (i, i+1) at i (first:
    extension + d). Only the links inside the active domain (rows j0:j1,
    columns i0:i1) exist this step: its border is a free edge."""
    i = np.int64(i)
    if i > i0:
        px[l, j, i - 1] -= dz; hx[l, j, i - 1] -= dx
    if i + 1 < i1:
        px[l, j, i] += dz; hx[l, j, i] += dx
    if j > j0:
        py[l, j - 1, i] -= dz; hy[l, j - 1, i] -= dy
    if j + 1 < j1:
        py[l, j, i] += dz; hy[l, j, i] += dy


@njit(fastmath=_FASTMATH, forceinline=True)
def _parent_elastic(rx, ry, rz, n0, n1, n2, s, e, hv, law):
    """Force of the parent link on its node for the link's extension ``r``,
    if the link stays elastic; and whether it does (no compaction, no
    tension cut-off, no Mohr–Coulomb slip)."""
    kv, kpa, pre, tensa, coha, tanphi, kh = law
    w = -(rx * n0 + ry * n1 + rz * n2)            # sinkage along the normal
    fe = kv * (w - s - e)
    fn = pre * n2 + fe
    tx = rx + w * n0; ty = ry + w * n1; tz = rz + w * n2
    tn2 = tx * tx + ty * ty + tz * tz
    capt = coha + (fn if fn > 0.0 else 0.0) * tanphi
    ok = not (fe > kpa * hv) and not (fe < -tensa) and not (kh * kh * tn2 > capt * capt)
    return ok, fn * n0 - kh * tx, fn * n1 - kh * ty, fn * n2 - kh * tz


@njit(fastmath=_FASTMATH, forceinline=True)
def _contact(wx, wy, wz, kc, c0, c1, c2, ccv, pen, cvel, h, m, n0, n1, n2, sphi, cphi,
             coha2, flowing):
    """Contact along ``c`` on the undamped velocity ``w``: backward Euler on
    the penetration, repulsive only; then the column's confinement. Returns
    the new velocity, the contact force [N] along ``c`` (0 where there is no
    contact; its opposite acts on the body) and the confinement's force [N,
    world frame] on the node, which the fixed world carries.

    Confinement. A column under a curved body is pushed along ``c``, which
    leans away from the terrain normal ``n``: its in-plane part ``t`` would
    shove the column sideways, out from under the body (the anchor's own
    in-plane stiffness, Janosi's, is ~100x softer than its vertical one).
    In soil the column meets the soil around it, which resists being pushed
    outward up to Rankine's passive pressure ``Kp σ + 2 c sqrt(Kp)``,
    ``Kp = (1 + sin φ)/(1 - sin φ)`` (σ the compressive part of the push per
    area: the most lateral stress a Mohr–Coulomb soil takes under it). It
    acts as a one-sided, rate-independent resistance (a friction against the
    ground, so it only ever takes energy) to the node's outward motion along
    ``t``, and only of the outward speed the push itself gives the node
    this step: a column under an indenter stays under it and is compacted
    along ``n``, as Bekker's columns are, and is squeezed out only where the
    push beats the passive pressure (surfaces steeper than ``atan(Kp)``, 70°
    at φ = 28°). Shear from the body's friction (traction, a braked wheel on
    a slope) is not resisted: that is the anchor's Mohr–Coulomb law. On a
    slope ``Kp`` is Coulomb's for the ground's rise along ``t`` (greater
    uphill, smaller downhill, none where the ground falls away steeper than
    φ). A column whose anchor slips this step, or has slipped more than
    :data:`LOOSE_SLIP` (``flowing``: its base fails or failed in shear under
    a spinning, skidding or ploughing body) flows with the soil around it,
    and nothing confines it. ``sphi``, ``cphi``: sin φ,
    cos φ; ``coha2``: the cohesion's part ``2 c sqrt(Kp)`` on flat ground
    times the cell's area [N]."""
    qn = wx * c0 + wy * c1 + wz * c2
    a = h * (h * kc + ccv)
    qn_new = (m * qn + h * kc * pen + a * cvel) / (m + a)
    fcn = m * (qn_new - qn) / h
    push = kc > 0.0 and fcn > 0.0
    dq = qn_new - qn
    wx = wx + dq * c0 if push else wx
    wy = wy + dq * c1 if push else wy
    wz = wz + dq * c2 if push else wz
    # the outward in-plane direction of the push, and the node's speed along it
    cv = c0 * n0 + c1 * n1 + c2 * n2
    t0 = c0 - cv * n0; t1 = c1 - cv * n1; t2 = c2 - cv * n2
    tt = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    inv_t = 1.0 / tt if tt > 1e-9 else 0.0
    ut = (wx * t0 + wy * t1 + wz * t2) * inv_t
    # Coulomb's passive coefficient for ground rising at beta along t (a
    # smooth vertical face): cos^2 phi / (1 - sqrt(sin phi sin(phi + beta) /
    # cos beta))^2, Rankine's (1 + sin phi)/(1 - sin phi) on flat ground; where
    # the ground falls away steeper than phi (beta < -phi) it has no passive
    # resistance left (such a slope stands by its cohesion alone, all used)
    sb = t2 * inv_t
    cb = math.sqrt(1.0 - sb * sb) if sb * sb < 1.0 else 0.0
    spb = sphi * cb + cphi * sb
    q = (sphi * spb / cb if cb > 0.0 else 2.0) if spb > 0.0 else -1.0
    rt = math.sqrt(q) if 0.0 < q < 0.999999 else 0.0
    kp = 0.0 if q < 0.0 else (cphi * cphi / ((1.0 - rt) * (1.0 - rt)) if q < 0.999999 else 1e12)
    comp = fcn * (-cv if cv < 0.0 else 0.0)
    cap = h * (kp * comp + (coha2 if kp > 0.0 else 0.0)) / m
    # it takes back at most what the push itself gave the node outward this
    # step: motion from the anchors, the links or the contact's friction
    # (shear, traction, a slope's Mohr–Coulomb failure) is not its business
    cap = cap if cap < dq * tt else dq * tt
    # a column whose base already fails in shear (Mohr–Coulomb slip: under a
    # spinning or skidding body) flows with the soil around: nothing holds it
    cap = 0.0 if flowing else cap
    dv = (ut if ut < cap else cap) if push and ut > 0.0 else 0.0
    dv *= inv_t
    fw = m * dv / h
    return (wx - dv * t0, wy - dv * t1, wz - dv * t2, fcn if push else 0.0,
            -fw * t0, -fw * t1, -fw * t2)


@njit(fastmath=_FASTMATH, forceinline=True)
def _damp(wx, wy, wz, n0, n1, n2, d3, d4, damph, flat):
    """Implicit anchor viscosity: the normal and tangential parts of the
    velocity scaled by their backward-Euler factors: ``d3`` and ``damph``
    for an elastic anchor, ``-d3`` and ``d4`` where the fix-up negated
    ``d3``. ``flat``: the normal is (0, 0, 1)."""
    dv = d3 if d3 > 0.0 else -d3
    dh = damph if d3 > 0.0 else d4
    if flat:
        return wx * dh, wy * dh, wz * dv
    vn = wx * n0 + wy * n1 + wz * n2
    vnd = vn * dv
    return ((wx - vn * n0) * dh + vnd * n0, (wy - vn * n1) * dh + vnd * n1,
            (wz - vn * n2) * dh + vnd * n2)


@njit(fastmath=_FASTMATH, forceinline=True)
def _move(uz0, qx, qy, qz, fl, rock, h):
    """New height of a node moving at ``q``, and its velocity: the rigid
    substratum stops it (no soil below it), and where the soil depth is zero
    the mass is the rock itself and stays put."""
    zn = uz0 + h * qz
    below = zn < fl
    zn = uz0 if rock else (fl if below else zn)
    qz = 0.0 if rock or (below and qz < 0.0) else qz
    return zn, (0.0 if rock else qx), (0.0 if rock else qy), qz


@njit(fastmath=_FASTMATH, forceinline=True, **_PIPELINE)
def carpet_region(h, cs, j0, j1, i0, i1, diag):
    """Advance the carpet by ``h`` seconds. Returns -1 if every velocity
    stayed finite and below ``c[C_VMAX]``, else the flat index (layer, row,
    column) of the first node that diverged; :data:`BAD_SHAPES` (and steps
    nothing) if the arrays' shapes do not match as documented below.

    Only rows ``j0:j1`` and columns ``i0:i1`` are stepped (an active domain;
    the rest sleeps, and the domain's border is a free edge).

    ``cs`` packs the arrays, written in place (``Carpet.kernel_args``):
    ``(c, kv_l, kphia_l, preload_l, nrm, cap, floor, u, vel, S, H, E, slip,
    px, py, hx, hy, fext, cn, ck, cc, cpen, cvn, fc, bufc, bufn, lf)``;
    no two of them (nor ``diag``) may share memory (see :class:`_NoAlias`).
    Static: ``kv_l, kphia_l, preload_l`` per layer [N/m, N/m^n, N];
    ``nrm (3, ny, nx)`` rest normals; ``cap (nl, ny, nx)`` compaction capacity
    of each parent link [m] (soil depth share); ``floor (nl, ny, nx)`` the
    lowest displacement ``uz`` [m] a node can have (the substratum); a node
    with ``floor >= 0`` rests on it (no soil: rock, of capacity 0).
    State (nl, ny, nx): displacements ``u (3, nl, ny, nx)`` [m] from rest,
    velocities ``vel (3, nl, ny, nx)`` [m/s], plastic compaction ``S`` [m]
    and its hardening variable ``H``, excavation ``E`` [m], accumulated shear
    slip [m], plastic offsets of the vertical (``px``, ``py``) and in-plane
    (``hx``, ``hy``) neighbour links [m].
    ``fext (3, ny, nx)``: external force on surface nodes [N].
    Contacts of the surface nodes, integrated implicitly (backward Euler on
    the penetration, so that a stiff contact never limits the step):
    ``ck, cc (ny, nx)`` contact stiffness [N/m] and viscosity [N s/m] (0 = no
    contact), ``cn (3, ny, nx)`` unit normal pushing the node out of the body,
    ``cpen`` penetration at the start of the step [m], ``cvn`` the body
    surface's velocity along ``cn`` [m/s]. ``fc (ny, nx)`` receives the
    repulsive force [N] applied along ``cn`` (its opposite acts on the body).
    Work buffers (their contents on entry do not matter; they may be
    larger): ``bufc, bufn (5, nl, nx)``, ``lf (2, nx+1)``.
    ``diag (3,)`` is added the total force [N] the fixed world (anchors,
    substratum, environment viscosity) exerted on the soil during the step,
    so that momentum can be balanced exactly.
    """
    (c, kv_l, kphia_l, preload_l, nrm, cap, floor, u, vel, S, H, E, slip, px, py, hx, hy,
     fext, cn, ck, cc, cpen, cvn, fc, bufc, bufn, lf) = cs
    ux = u[0]; uy = u[1]; uz = u[2]
    vx = vel[0]; vy = vel[1]; vz = vel[2]
    nl, ny, nx = uz.shape
    m = c[C_MASS]
    inv_m = 1.0 / m
    m_h = m / h
    g = c[C_G]
    kh = c[C_KH]
    coha = c[C_COHA]
    tanphi = c[C_TANPHI]
    tensa = c[C_TENSA]
    gx = c[C_GX]; gy = c[C_GY]
    kpx = c[C_KPX]; kpy = c[C_KPY]
    xk = (gx, c[C_CAPX], kpx, c[C_HCAPX], c[C_DX])
    yk = (gy, c[C_CAPY], kpy, c[C_HCAPY], c[C_DY])
    dampv = 1.0 / (1.0 + h * c[C_GAMV])
    damph = 1.0 / (1.0 + h * c[C_GAMH])
    dig = c[C_DIG]
    n_exp = c[C_N]; s0 = c[C_S0]
    expo = c[C_EXPO] > 0.5
    vmax = c[C_VMAX]
    flat_all = c[C_FLAT] > 0.5
    inv_gx = 1.0 / gx if gx > 0.0 else 0.0
    inv_gy = 1.0 / gy if gy > 0.0 else 0.0
    inv_kpx = 1.0 / kpx if kpx > 0.0 else 0.0
    inv_kpy = 1.0 / kpy if kpy > 0.0 else 0.0
    inv_kh = 1.0 / kh
    # the friction angle's sine and cosine, and the cohesion's passive
    # resistance 2 c sqrt(Kp) A on flat ground, for the confinement of a
    # pressed column (_contact)
    cphi = 1.0 / math.sqrt(1.0 + tanphi * tanphi)
    sphi = tanphi * cphi
    coha2 = 2.0 * coha * math.sqrt((1.0 + sphi) / (1.0 - sphi))
    has_x = gx > 0.0 or kpx > 0.0
    has_y = gy > 0.0 or kpy > 0.0
    # a link part of zero stiffness keeps no rest offset: it follows
    fix_x = inv_gx == 0.0 or inv_kpx == 0.0
    fix_y = inv_gy == 0.0 or inv_kpy == 0.0
    top = nl - 1
    bad = -1
    dgx = 0.0; dgy = 0.0; dgz = 0.0
    # the active domain (indices known non-negative, so that loops vectorise)
    j0 = max(j0, 0); j1 = min(j1, ny)
    i0 = max(i0, 0); i1 = min(i1, nx)
    # every node array has the shape of uz, every surface array that of one of
    # its layers (Carpet.kernel_args makes them so). Tested here, the compiler
    # knows it in the loops: one offset per row serves all the arrays, instead
    # of one per array, held in registers and mostly spilled to the stack
    # (the larger part of a narrow row's fixed cost)
    sh = uz.shape
    s2 = (ny, nx)
    shaped = (u.shape[1:] == sh and vel.shape[1:] == sh and cap.shape == sh
              and floor.shape == sh and S.shape == sh and H.shape == sh and E.shape == sh
              and slip.shape == sh and px.shape == sh and py.shape == sh and hx.shape == sh
              and hy.shape == sh and nrm.shape[1:] == s2 and fext.shape[1:] == s2
              and cn.shape[1:] == s2 and ck.shape == s2 and cc.shape == s2
              and cpen.shape == s2 and cvn.shape == s2 and fc.shape == s2)
    if not shaped:
        bad = BAD_SHAPES
    if shaped and j0 < j1 and i0 < i1:           # one exit (see Speed above)
        ui0 = np.uint64(i0); ui1 = np.uint64(i1)
        uix1 = np.uint64(i1 - 1)                 # x-links (i, i+1) for i < i1 - 1
        # bufc: forces on the row (planes 0-2), anchor damping factors (3, 4).
        # bufn: the y-links' reactions on the row, then on the next (1, 2); a
        # layer's parent-link reaction on the layer below (0, 3, 4), then the
        # speeds (0). lf: x-link forces, lf[:, i+1] on link (i, i+1)
        for i in range(ui0, ui1 + _U1):
            lf[0, i] = 0.0            # no link past the edges (nor any without x-links)
        for i in range(ui0, ui1 + _U1):
            lf[1, i] = 0.0
        for a in range(1, 3):
            for l in range(nl):
                for i in range(ui0, ui1):
                    bufn[a, l, i] = 0.0   # nothing before the first row
        for j in range(j0, j1):
            ylinks = has_y and j + 1 < j1
            flat = True
            ncontact = 0
            nstale = 0
            for l in range(nl):
                # --- x-links (i, i+1): the elastic ones here, the yielding counted
                # and their rest offsets moved below. The surface's loop also
                # counts the row's contacts and its stale contact forces.
                nyield = 0
                if has_x and l == top:
                    for i in range(ui0, uix1):
                        fz, fx, n = _link(uz[l, j, i + _U1] - uz[l, j, i], px[l, j, i], H[l, j, i],
                                          H[l, j, i + _U1], vz[l, j, i + _U1] - vz[l, j, i],
                                          ux[l, j, i + _U1] - ux[l, j, i], hx[l, j, i], xk)
                        lf[0, i + _U1] = fz; lf[1, i + _U1] = fx
                        nyield += n
                        ncontact += ck[j, i] > 0.0
                        nstale += fc[j, i] != 0.0
                    ncontact += ck[j, i1 - 1] > 0.0
                    nstale += fc[j, i1 - 1] != 0.0
                elif has_x:
                    for i in range(ui0, uix1):
                        fz, fx, n = _link(uz[l, j, i + _U1] - uz[l, j, i], px[l, j, i], H[l, j, i],
                                          H[l, j, i + _U1], vz[l, j, i + _U1] - vz[l, j, i],
                                          ux[l, j, i + _U1] - ux[l, j, i], hx[l, j, i], xk)
                        lf[0, i + _U1] = fz; lf[1, i + _U1] = fx
                        nyield += n
                elif l == top:
                    for i in range(ui0, ui1):
                        ncontact += ck[j, i] > 0.0
                        nstale += fc[j, i] != 0.0
                if has_x and (nyield > 0 or fix_x):
                    for i in range(ui0, uix1):
                        px[l, j, i], hx[l, j, i] = _link_offsets(
                            uz[l, j, i + _U1] - uz[l, j, i], px[l, j, i], H[l, j, i],
                            H[l, j, i + _U1], ux[l, j, i + _U1] - ux[l, j, i], hx[l, j, i], xk,
                            inv_gx, inv_kpx)
                # --- y-links (j, j+1): the row's forces start from the reactions
                # of the links to the row before; the links' own reactions wait
                # in their place for the next row
                nyield = 0
                if ylinks:
                    for i in range(ui0, ui1):
                        fz, fy, n = _link(uz[l, j + 1, i] - uz[l, j, i], py[l, j, i], H[l, j, i],
                                          H[l, j + 1, i], vz[l, j + 1, i] - vz[l, j, i],
                                          uy[l, j + 1, i] - uy[l, j, i], hy[l, j, i], yk)
                        bufc[1, l, i] = bufn[1, l, i] + fy
                        bufc[2, l, i] = bufn[2, l, i] + fz
                        bufn[1, l, i] = -fy
                        bufn[2, l, i] = -fz
                        nyield += n
                else:
                    for i in range(ui0, ui1):
                        bufc[1, l, i] = bufn[1, l, i]
                        bufc[2, l, i] = bufn[2, l, i]
                if ylinks and (nyield > 0 or fix_y):
                    for i in range(ui0, ui1):
                        py[l, j, i], hy[l, j, i] = _link_offsets(
                            uz[l, j + 1, i] - uz[l, j, i], py[l, j, i], H[l, j, i], H[l, j + 1, i],
                            uy[l, j + 1, i] - uy[l, j, i], hy[l, j, i], yk, inv_gy, inv_kpy)
                # --- parent link (anchor for layer 0, node below otherwise), with
                # the x-links gathered: the elastic ones here, the others marked.
                # A surface mass resting on the rock under a body has the rock's
                # load on its shear plane too: marked as well, when in contact.
                law = (kv_l[l], kphia_l[l], preload_l[l], tensa, coha, tanphi, kh)
                rockload = l == top and ncontact > 0
                nplastic = 0
                nflat = 0
                # (flat ground everywhere: the normal is (0, 0, 1), nothing to read)
                if l == 0 and flat_all:
                    for i in range(ui0, ui1):
                        ok, fx, fy, fz = _parent_elastic(ux[0, j, i], uy[0, j, i], uz[0, j, i],
                                                         0.0, 0.0, 1.0, S[0, j, i], E[0, j, i],
                                                         H[0, j, i], law)
                        if rockload:
                            ok = ok & ~((ck[j, i] > 0.0) & (uz[0, j, i] <= floor[0, j, i]))
                        fx = fx if ok else 0.0; fy = fy if ok else 0.0; fz = fz if ok else 0.0
                        bufc[0, 0, i] = (lf[1, i + _U1] - lf[1, i]) + fx
                        bufc[1, 0, i] += fy
                        bufc[2, 0, i] += (lf[0, i + _U1] - lf[0, i]) + fz
                        bufc[3, 0, i] = dampv if ok else _PLASTIC
                        dgx += fx; dgy += fy; dgz += fz
                        nplastic += not ok
                elif l == 0:
                    for i in range(ui0, ui1):
                        n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                        ok, fx, fy, fz = _parent_elastic(ux[0, j, i], uy[0, j, i], uz[0, j, i],
                                                         n0, n1, n2, S[0, j, i], E[0, j, i],
                                                         H[0, j, i], law)
                        if rockload:
                            ok = ok & ~((ck[j, i] > 0.0) & (uz[0, j, i] <= floor[0, j, i]))
                        fx = fx if ok else 0.0; fy = fy if ok else 0.0; fz = fz if ok else 0.0
                        bufc[0, 0, i] = (lf[1, i + _U1] - lf[1, i]) + fx
                        bufc[1, 0, i] += fy
                        bufc[2, 0, i] += (lf[0, i + _U1] - lf[0, i]) + fz
                        bufc[3, 0, i] = dampv if ok else _PLASTIC
                        dgx += fx; dgy += fy; dgz += fz
                        nplastic += not ok
                        nflat += (n0 == 0.0) & (n1 == 0.0) & (n2 == 1.0)
                else:
                    # its reaction on the node below waits in bufn[3:5], bufn[0]
                    if flat_all:
                        for i in range(ui0, ui1):
                            ok, fx, fy, fz = _parent_elastic(
                                ux[l, j, i] - ux[l - 1, j, i], uy[l, j, i] - uy[l - 1, j, i],
                                uz[l, j, i] - uz[l - 1, j, i], 0.0, 0.0, 1.0, S[l, j, i],
                                E[l, j, i], H[l, j, i], law)
                            if rockload:
                                ok = ok & ~((ck[j, i] > 0.0) & (uz[l, j, i] <= floor[l, j, i]))
                            fx = fx if ok else 0.0; fy = fy if ok else 0.0; fz = fz if ok else 0.0
                            bufc[0, l, i] = (lf[1, i + _U1] - lf[1, i]) + fx
                            bufc[1, l, i] += fy
                            bufc[2, l, i] += (lf[0, i + _U1] - lf[0, i]) + fz
                            bufc[3, l, i] = dampv if ok else _PLASTIC
                            bufn[0, l, i] = fx; bufn[3, l, i] = fy; bufn[4, l, i] = fz
                            nplastic += not ok
                    else:
                        for i in range(ui0, ui1):
                            n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                            ok, fx, fy, fz = _parent_elastic(
                                ux[l, j, i] - ux[l - 1, j, i], uy[l, j, i] - uy[l - 1, j, i],
                                uz[l, j, i] - uz[l - 1, j, i], n0, n1, n2, S[l, j, i],
                                E[l, j, i], H[l, j, i], law)
                            if rockload:
                                ok = ok & ~((ck[j, i] > 0.0) & (uz[l, j, i] <= floor[l, j, i]))
                            fx = fx if ok else 0.0; fy = fy if ok else 0.0; fz = fz if ok else 0.0
                            bufc[0, l, i] = (lf[1, i + _U1] - lf[1, i]) + fx
                            bufc[1, l, i] += fy
                            bufc[2, l, i] += (lf[0, i + _U1] - lf[0, i]) + fz
                            bufc[3, l, i] = dampv if ok else _PLASTIC
                            bufn[0, l, i] = fx; bufn[3, l, i] = fy; bufn[4, l, i] = fz
                            nplastic += not ok
                            nflat += (n0 == 0.0) & (n1 == 0.0) & (n2 == 1.0)
                    for i in range(ui0, ui1):
                        bufc[0, l - 1, i] -= bufn[0, l, i]
                        bufc[1, l - 1, i] -= bufn[3, l, i]
                        bufc[2, l - 1, i] -= bufn[4, l, i]
                flat = flat and (flat_all or nflat == i1 - i0)
                if nplastic > 0:
                    # the parent links that yield or slip, in full (scalar)
                    kv = kv_l[l]
                    kpa = kphia_l[l]
                    pre = preload_l[l]
                    inv_kv = 1.0 / kv
                    for i in range(ui0, ui1):
                        if bufc[3, l, i] != _PLASTIC:
                            continue
                        n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                        if l > 0:
                            rx = ux[l, j, i] - ux[l - 1, j, i]
                            ry = uy[l, j, i] - uy[l - 1, j, i]
                            rz = uz[l, j, i] - uz[l - 1, j, i]
                        else:
                            rx = ux[l, j, i]; ry = uy[l, j, i]; rz = uz[l, j, i]
                        w = -(rx * n0 + ry * n1 + rz * n2)       # sinkage along the normal
                        s = S[l, j, i]
                        e = E[l, j, i]
                        fe = kv * (w - s - e)
                        qc = kpa * H[l, j, i]
                        capij = cap[l, j, i]
                        # viscosity belongs to the elastic branch: a yielding link is
                        # rate-independent (ideal plasticity), so its damper is off
                        dv = dampv
                        dh = damph
                        if fe > qc:
                            # plastic compaction along the hardening curve, until the
                            # soil depth is used up (then the substratum carries it)
                            s_new = w - e - qc * inv_kv
                            if s_new >= capij - e:
                                s_new = capij - e
                                fe = kv * (w - s_new - e)
                            else:
                                fe = qc
                                dv = 1.0
                            S[l, j, i] = s_new
                            H[l, j, i] = _hvar(s_new, n_exp, s0, expo)
                        elif fe < -tensa:
                            fe = -tensa
                            s_new = w - e + tensa * inv_kv
                            S[l, j, i] = s_new
                            H[l, j, i] = _hvar(s_new, n_exp, s0, expo)
                        fn = pre * n2 + fe
                        # tangential displacement and Mohr–Coulomb cap
                        tx = rx + w * n0; ty = ry + w * n1; tz = rz + w * n2
                        tn2 = tx * tx + ty * ty + tz * tz
                        # normal stress on the shear plane: the anchor's, plus, for a
                        # surface mass resting on the rock, the load the rock carries
                        # (the contact's last force, which then goes to the floor)
                        sig = fn
                        if l == top and uz[l, j, i] <= floor[l, j, i]:
                            if ck[j, i] > 0.0:
                                sig += fc[j, i] * (-cn[2, j, i] if cn[2, j, i] < 0.0 else 0.0)
                            elif fext[2, j, i] < 0.0:
                                # out of contact, the external force pressing it onto
                                # the rock (a user's push, the refinement surface's
                                # weight) is on the shear plane too: else a mass
                                # pushed sideways there slides off at once
                                sig -= fext[2, j, i]
                        capt = coha + (sig if sig > 0.0 else 0.0) * tanphi
                        if kh * kh * tn2 > capt * capt:
                            tn = math.sqrt(tn2)
                            d_slip = tn - capt * inv_kh
                            sc = d_slip / tn
                            # material flows past: move the node back to the yield surface
                            ux[l, j, i] -= tx * sc; uy[l, j, i] -= ty * sc; uz[l, j, i] -= tz * sc
                            # the neighbour links bind the material, not the grid
                            # point: the material that flowed keeps its strain
                            # against the neighbours (their rest offsets take the
                            # node's move back). Else a link the flow should relax
                            # stays stretched and drives the flow without end.
                            _follow_flow(px, py, hx, hy, l, j, i, j0, j1, i0, i1,
                                         tx * sc, ty * sc, tz * sc)
                            tx -= tx * sc; ty -= ty * sc; tz -= tz * sc
                            dh = 1.0
                            slip[l, j, i] += d_slip
                            # excavation: the slip carries soil away, the surface (and
                            # the mass with it) drops, the compression stays as it was
                            room = capij - S[l, j, i] - e
                            de = dig * d_slip
                            de = de if de < room else (room if room > 0.0 else 0.0)
                            E[l, j, i] = e + de
                            ux[l, j, i] -= de * n0; uy[l, j, i] -= de * n1; uz[l, j, i] -= de * n2
                        fx = fn * n0 - kh * tx
                        fy = fn * n1 - kh * ty
                        fz = fn * n2 - kh * tz
                        bufc[0, l, i] += fx; bufc[1, l, i] += fy; bufc[2, l, i] += fz
                        bufc[3, l, i] = -dv; bufc[4, l, i] = dh
                        if l > 0:
                            bufc[0, l - 1, i] -= fx; bufc[1, l - 1, i] -= fy
                            bufc[2, l - 1, i] -= fz
                        else:
                            dgx += fx; dgy += fy; dgz += fz
            # --- integrate the row, layer by layer: velocity (explicit forces,
            # the contact, the anchors' viscosity), position, the substratum;
            # the speeds go to bufn[0] for the divergence check
            nbad = 0
            for l in range(nl):
                # the external force acts on the surface masses only
                sf = inv_m if l == top else 0.0
                if l == top and ncontact > 0:
                    # a row touching a body (branch-free, so that it vectorises)
                    for i in range(ui0, ui1):
                        wx = vx[l, j, i] + h * (bufc[0, l, i] * inv_m + fext[0, j, i] * inv_m)
                        wy = vy[l, j, i] + h * (bufc[1, l, i] * inv_m + fext[1, j, i] * inv_m)
                        wz = vz[l, j, i] + h * (bufc[2, l, i] * inv_m - g + fext[2, j, i] * inv_m)
                        # contact first, on the undamped velocity: backward Euler
                        # on the penetration along the contact normal
                        kc = ck[j, i]; c0 = cn[0, j, i]; c1 = cn[1, j, i]; c2 = cn[2, j, i]
                        n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                        wx, wy, wz, fcn, fwx, fwy, fwz = _contact(
                            wx, wy, wz, kc, c0, c1, c2, cc[j, i], cpen[j, i], cvn[j, i], h, m,
                            n0, n1, n2, sphi, cphi, coha2,
                            ((bufc[3, l, i] < 0.0) & (bufc[4, l, i] == 1.0))
                            | (slip[l, j, i] > LOOSE_SLIP))
                        # the confinement is the soil around, anchored: a force of
                        # the fixed world on the soil
                        dgx += fwx; dgy += fwy; dgz += fwz
                        # then the viscosity of the anchors, implicit (unconditionally
                        # stable); the contact answers it at the next step
                        qx, qy, qz = _damp(wx, wy, wz, n0, n1, n2,
                                           bufc[3, l, i], bufc[4, l, i], damph, False)
                        fl = floor[l, j, i]
                        rock = fl >= 0.0
                        on_rock = rock | (uz[l, j, i] + h * qz < fl)
                        zn, qx, qy, qz = _move(uz[l, j, i], qx, qy, qz, fl, rock, h)
                        # a body pressing a mass that lies on the rock presses the
                        # rock: the mass does not move, so the contact is its
                        # penalty on the body's motion, and the rock's reaction
                        # (in diag) grows by as much
                        fr = kc * (cpen[j, i] + h * cvn[j, i]) + cc[j, i] * cvn[j, i]
                        press = on_rock & (kc > 0.0) & (fr > fcn)
                        dfr = fr - fcn
                        wx = wx + dfr * c0 * h * inv_m if press else wx
                        wy = wy + dfr * c1 * h * inv_m if press else wy
                        wz = wz + dfr * c2 * h * inv_m if press else wz
                        fc[j, i] = fr if press else fcn
                        dgx += (qx - wx) * m_h; dgy += (qy - wy) * m_h; dgz += (qz - wz) * m_h
                        ux[l, j, i] += h * qx; uy[l, j, i] += h * qy; uz[l, j, i] = zn
                        vx[l, j, i] = qx; vy[l, j, i] = qy; vz[l, j, i] = qz
                        sp = abs(qx) + abs(qy) + abs(qz)
                        bufn[0, l, i] = sp
                        nbad += not (sp < vmax)
                elif flat:
                    for i in range(ui0, ui1):
                        wx = vx[l, j, i] + h * (bufc[0, l, i] * inv_m + fext[0, j, i] * sf)
                        wy = vy[l, j, i] + h * (bufc[1, l, i] * inv_m + fext[1, j, i] * sf)
                        wz = vz[l, j, i] + h * (bufc[2, l, i] * inv_m - g + fext[2, j, i] * sf)
                        qx, qy, qz = _damp(wx, wy, wz, 0.0, 0.0, 1.0,
                                           bufc[3, l, i], bufc[4, l, i], damph, True)
                        zn, qx, qy, qz = _move(uz[l, j, i], qx, qy, qz, floor[l, j, i],
                                               floor[l, j, i] >= 0.0, h)
                        dgx += (qx - wx) * m_h; dgy += (qy - wy) * m_h; dgz += (qz - wz) * m_h
                        ux[l, j, i] += h * qx; uy[l, j, i] += h * qy; uz[l, j, i] = zn
                        vx[l, j, i] = qx; vy[l, j, i] = qy; vz[l, j, i] = qz
                        sp = abs(qx) + abs(qy) + abs(qz)
                        bufn[0, l, i] = sp
                        nbad += not (sp < vmax)
                else:
                    for i in range(ui0, ui1):
                        wx = vx[l, j, i] + h * (bufc[0, l, i] * inv_m + fext[0, j, i] * sf)
                        wy = vy[l, j, i] + h * (bufc[1, l, i] * inv_m + fext[1, j, i] * sf)
                        wz = vz[l, j, i] + h * (bufc[2, l, i] * inv_m - g + fext[2, j, i] * sf)
                        qx, qy, qz = _damp(wx, wy, wz, nrm[0, j, i], nrm[1, j, i], nrm[2, j, i],
                                           bufc[3, l, i], bufc[4, l, i], damph, False)
                        zn, qx, qy, qz = _move(uz[l, j, i], qx, qy, qz, floor[l, j, i],
                                               floor[l, j, i] >= 0.0, h)
                        dgx += (qx - wx) * m_h; dgy += (qy - wy) * m_h; dgz += (qz - wz) * m_h
                        ux[l, j, i] += h * qx; uy[l, j, i] += h * qy; uz[l, j, i] = zn
                        vx[l, j, i] = qx; vy[l, j, i] = qy; vz[l, j, i] = qz
                        sp = abs(qx) + abs(qy) + abs(qz)
                        bufn[0, l, i] = sp
                        nbad += not (sp < vmax)
            if ncontact == 0 and nstale > 0:
                for i in range(ui0, ui1):
                    fc[j, i] = 0.0
            if nbad > 0 and bad < 0:
                # the first diverged node, in the order of the plain loop
                for l in range(nl):
                    for i in range(i0, i1):
                        if not (bufn[0, l, i] < vmax):
                            bad = (l * ny + j) * nx + i
                            break
                    if bad >= 0:
                        break
    diag[0] += dgx
    diag[1] += dgy
    diag[2] += dgz
    return bad
