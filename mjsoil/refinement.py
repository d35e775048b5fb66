"""The refinement surface (paper §6–7): a dense height field between the
carpet (the *control network* below) and the vehicle geoms (above).

Model (§6.2, Fig. 10). An ``n x m`` network of masses ``m`` [kg] moving only
vertically; mass ``ij`` has a height ``x_ij`` [m] above its rest level
``z0_ij`` (world height ``z0 + x``) and is linked

- to its four grid neighbours by linear spring–dampers ``F_p`` (``k_p``
  [N/m], ``z_p`` [N s/m]); an edge mass simply has fewer links (a free edge);
- to the rest level by ``F_g`` (``k_g``, ``z_g``): a common rest level and a
  common viscous environment;
- to the control network by thresholded visco-elastic collisions ``F_c``
  (``k_c``, ``z_c``, ``r_c``): repulsive only, active while the gap is below
  ``r_c``, ``f = max(0, k_c (r_c - gap) - z_c d(gap)/dt)``.

  *Below*: the carpet's surface, bilinear between its surface masses at each
  refinement point; the reaction goes to the 4 surrounding carpet masses with
  the same bilinear weights (they sum to one), so the force on the refinement
  is exactly minus the force on the carpet, to round-off
  (:attr:`RefinementSurface.reaction_on_carpet`, to be added by the caller to
  ``carpet.f_ext[2]``).
  *Above*: each geom (MuJoCo type codes, ``size``, ``pos``, ``mat``), for the
  refinement masses in its bounding-box footprint, through its underside
  :func:`mjsoil.geometry.bottom_z`; the force pushes the mass down, its
  opposite acts on the geom, with the torque about the geom's centre.

Scheme: symplectic Euler (Cordis-Anima's ``x[n+1] = 2 x[n] - x[n-1] +
dt²/m f[n]``, viscous terms on the last velocity), the ground viscosity
``z_g`` implicit (it is diagonal: it never limits the step), the neighbour
and contact viscosities explicit. One mode ``(k, z_e explicit)`` is stable iff
``ω² h² + 2 (z_e - z_g) h / m < 4`` (:func:`mjsoil.modes.stable_dt_mode`);
the surface's own bound :func:`stable_dt` takes the highest mode plus both
contacts, ``ω² = (k_g + λ_max k_p + 2 k_c)/m``, ``γ = (λ_max z_p + 2 z_c)/m``,
and steps are cut into the fewest substeps that keep ``h <= 0.9`` of it.
Forcing substeps above the bound is a ValueError. The carpet and the geoms
stay where they are during one step (the caller advances them), and the
reported forces are averages over the substeps, so that their impulse is the
refinement's.

Units and scaling. :class:`RefinementParams` are the paper's: per link and
per mass (N/m, N s/m, m), not per area. They are used as given on the grid
you choose; nothing is rescaled with the cell size. If you want a surface
that converges as its grid is refined, scale them as a membrane: with cell
size ``a``, keep ``k_p, z_p`` (a membrane tension [N/m] is a per-link
stiffness that does not depend on ``a``), and scale ``k_g, z_g, k_c, z_c``
and the mass with ``a²`` (per-area quantities). The characteristic length of
the filter, ``a/α`` with ``cosh α = 1 + k_g/2k_p`` (§7.1), is then
invariant.

Mass. The paper gives none. The default (:func:`default_mass`) makes the
highest mode critically damped *as the paper ran it*, one step per sample at
150 Hz: the sampled oscillator of the top mode (``k = k_g + λ_max k_p``,
``z = λ_max z_p`` explicit, ``z_g`` implicit) has a double root for
``m = ((z + k h - z_g)² + 4 z_g z) / 4k`` (:func:`mjsoil.modes.critical_mass`).
For the paper's set on 175 x 175 masses that is 3.317 g (the
continuous-time critical mass ``(z + z_g)²/4k`` is 1.751 g, and it needs two
substeps at 150 Hz); with it the paper's configuration runs at 150 Hz in one
substep per sample, at 57 % of the stability bound (11.6 ms, contacts
included). The paper's set then has its 8 lowest modes (λ < 0.0025)
over-damped and the least damped one at ζ = 0.22 (λ = z_g/z_p = 0.2); see
``python -m mjsoil.modes`` for the table and plot.

Rest level. By default ``z0`` is the carpet's rest surface plus ``r_c``: a
relaxed surface then *rests on* the control surface, touching it at the
collision threshold with zero force, which is an equilibrium for any
``k_g`` (``r_c/2`` would be a compressed state, not at rest). Give
``rest_level`` (a world height [m], or an (n, m) array) for the paper's
common rest level on a rigid substratum far below the soil (§7.2b, with
``k_g > 0`` it sets the characteristic slope). The initial state is each
mass's own equilibrium between its ground link and the carpet below it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from . import _validate as v
from . import geometry as G
from . import modes as _modes
from ._numba import njit

#: the paper's sampling rate [Hz] and step [s] (§7.2c)
PAPER_RATE = _modes.PAPER_RATE
PAPER_DT = 1.0 / PAPER_RATE
#: the paper's grids: 175 x 175 refinement masses over 28 x 28 soil masses (§8)
PAPER_SHAPE = _modes.PAPER_SHAPE
PAPER_CARPET = (28, 28)
#: fraction of the stability bound used when the surface picks its own substeps
SAFETY = 0.9
#: rms speed [m/s] of the refinement masses above which it is declared diverged
V_DIVERGED = 100.0
#: refinement masses per carpet cell when ``shape`` is not given
DEFAULT_FACTOR = 6
_NO_WRENCH = np.zeros((0, 3))
_NO_WRENCH.setflags(write=False)

_FM = {"nsz", "arcp", "contract", "reassoc"}
_GEOM_TYPES = (G.SPHERE, G.CAPSULE, G.ELLIPSOID, G.CYLINDER, G.BOX)
#: how many of the three size entries each geom type uses (MuJoCo leaves the rest 0);
#: -1 for codes that are not supported
_SIZE_LUT = np.full(max(_GEOM_TYPES) + 1, -1, np.int64)
for _t, _u in ((G.SPHERE, 1), (G.CAPSULE, 2), (G.ELLIPSOID, 3), (G.CYLINDER, 2), (G.BOX, 3)):
    _SIZE_LUT[_t] = _u
_COLS = np.arange(3)[None, :]


# -- parameters -----------------------------------------------------------

@dataclass(frozen=True)
class RefinementParams:
    """Links of the refinement surface, per link and per mass (the paper's
    units, §7.2c). Defaults: the paper's set (Fig. 15).

    ``k_g`` [N/m], ``z_g`` [N s/m]: each mass to the rest level (ground).
    ``k_p`` [N/m], ``z_p`` [N s/m]: each mass to each of its 4 neighbours.
    ``k_c`` [N/m], ``z_c`` [N s/m], ``r_c`` [m]: the thresholded collisions
    with the carpet below and the geoms above.
    """

    k_g: float = 0.0
    z_g: float = 0.01
    k_p: float = 3.0
    z_p: float = 0.05
    k_c: float = 1.0
    z_c: float = 0.01
    r_c: float = 0.01

    def __post_init__(self):
        units = dict(k_g="N/m", z_g="N s/m", k_p="N/m", z_p="N s/m",
                     k_c="N/m", z_c="N s/m", r_c="m")
        for f in fields(self):
            if f.name == "r_c":
                val = v.positive("r_c", self.r_c, "m")
            else:
                val = v.nonnegative(f.name, getattr(self, f.name), units[f.name])
            object.__setattr__(self, f.name, val)

    def replace(self, **kw) -> "RefinementParams":
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(kw) - set(d)
        if unknown:
            raise ValueError(f"unknown RefinementParams field(s) {sorted(unknown)}; "
                             f"valid: {', '.join(d)}")
        d.update(kw)
        return RefinementParams(**d)


def stable_dt(params: RefinementParams, mass: float, shape) -> float:
    """Stability bound [s] of the surface, contacts above and below included
    (sufficient: ``h² K + 2 h Z_explicit < 4 M`` with K's and Z's largest
    eigenvalues bounded by the top mode plus two contacts)."""
    lm = _modes.lam_max(shape)
    w2 = (params.k_g + lm * params.k_p + 2.0 * params.k_c) / mass
    gam = (lm * params.z_p + 2.0 * params.z_c) / mass
    if w2 <= 0.0:
        return 2.0 / gam if gam > 0.0 else math.inf
    return (-gam + math.sqrt(gam * gam + 4.0 * w2)) / w2


def default_mass(params: RefinementParams, shape) -> float:
    """The mass used when none is given [kg]: the highest mode critically
    damped at the paper's 150 Hz, one step per sample
    (:func:`mjsoil.modes.critical_mass` with ``dt = 1/150``); where no mass
    can make it critical at that rate (``k dt`` above its viscosity), the
    continuous-time critical mass."""
    try:
        return _modes.critical_mass(params, shape, dt=PAPER_DT)
    except ValueError:
        pass
    try:
        return _modes.critical_mass(params, shape, dt=None)
    except ValueError as e:
        raise ValueError(f"cannot choose a default mass for these parameters ({e}); "
                         f"give mass= explicitly") from None


# -- kernels --------------------------------------------------------------

@njit(fastmath=_FM)
def carpet_rows(rest, uz, vz, seg, tx, rz, rv):
    """The carpet's surface interpolated along x onto the refinement's
    columns, for every carpet row: ``rz (ny, m)`` height [m], ``rv`` vertical
    velocity [m/s]. ``rest, uz, vz (ny, nx)``: the carpet's rest height,
    vertical displacement and velocity; refinement columns ``seg[ic] <= i <
    seg[ic+1]`` lie between carpet columns ``ic`` and ``ic+1``, at weight
    ``tx[i]`` from ``ic``. The y half of the bilinear interpolation is done per
    refinement row (:func:`sample_carpet`, and inside the step)."""
    ny, nx = rest.shape
    for jc in range(ny):
        for ic in range(nx - 1):
            a = rest[jc, ic] + uz[jc, ic]
            d = rest[jc, ic + 1] + uz[jc, ic + 1] - a
            b = vz[jc, ic]
            e = vz[jc, ic + 1] - b
            for i in range(seg[ic], seg[ic + 1]):
                rz[jc, i] = a + tx[i] * d
                rv[jc, i] = b + tx[i] * e


@njit(fastmath=_FM)
def sample_carpet(rz, rv, iy, ty, z0, sb, sd):
    """Carpet surface under each refinement mass (bilinear between the
    carpet's surface masses): ``sb (n, m)`` its height above the rest level
    ``z0`` [m], ``sd`` its vertical velocity [m/s], from the rows of
    :func:`carpet_rows` and the lower carpet row and weight ``iy, ty (n,)``
    of each refinement row."""
    n, m = sb.shape
    ny = rz.shape[0]
    for j in range(n):
        j0 = iy[j]
        j1 = j0 + 1 if j0 + 1 < ny else j0
        wy = ty[j]
        for i in range(m):
            sb[j, i] = (1.0 - wy) * rz[j0, i] + wy * rz[j1, i] - z0[j, i]
            sd[j, i] = (1.0 - wy) * rv[j0, i] + wy * rv[j1, i]


@njit(fastmath=_FM)
def rows_to_carpet(rr, scale, seg, tx, out):
    """Reaction on the carpet: ``out (ny, nx)`` [N, up] receives ``-scale`` times
    the pushes ``rr (ny, m)`` already spread onto carpet rows (y weights),
    spread onto carpet columns with the x weights of :func:`carpet_rows`."""
    ny, nx = out.shape
    out[:, :] = 0.0
    for jc in range(ny):
        r = rr[jc]
        o = out[jc]
        for ic in range(nx - 1):
            s0 = 0.0
            s1 = 0.0
            for i in range(seg[ic], seg[ic + 1]):
                s0 += (1.0 - tx[i]) * r[i]
                s1 += tx[i] * r[i]
            o[ic] -= scale * s0
            o[ic + 1] -= scale * s1


@njit
def geom_boxes(types, size, pos, mat, x0, dx, nx, y0, dy, ny, x, v, z0, reach, box):
    """Footprint of each geom on the refinement grid: ``box[g] = (i0, i1, j0,
    j1, k0)``, columns ``i0 <= i < i1`` and rows ``j0 <= j < j1`` whose points
    lie in the geom's bounding box (``ny == 1``: the chain's row at ``y0``),
    and the offset ``k0`` of its entries in the flat per-entry buffers. A
    geom whose lowest point stays above every mass of its footprint by more
    than ``reach`` [m] (plus what the mass can travel, ``|v| * horizon``,
    folded into ``reach`` by the caller as ``r_c + |v| T`` per mass) gets an
    empty box. Returns the total number of entries."""
    total = 0
    r_c, horizon = reach[0], reach[1]
    for g in range(types.shape[0]):
        xmin, xmax, ymin, ymax, zmin, zmax = G.aabb(types[g], size[g], pos[g], mat[g])
        i0 = max(0, int(math.ceil((xmin - x0) / dx)))
        i1 = min(nx, int(math.floor((xmax - x0) / dx)) + 1)
        j0 = 0
        j1 = 0
        if ny == 1:
            if ymin <= y0 <= ymax:
                j1 = 1
        else:
            j0 = max(0, int(math.ceil((ymin - y0) / dy)))
            j1 = min(ny, int(math.floor((ymax - y0) / dy)) + 1)
        near = False
        if i1 > i0 and j1 > j0:
            for j in range(j0, j1):
                for i in range(i0, i1):
                    if z0[j, i] + x[j, i] + r_c + abs(v[j, i]) * horizon >= zmin:
                        near = True
                        break
                if near:
                    break
        if not near:
            i0 = 0; i1 = 0; j0 = 0; j1 = 0
        box[g, 0] = i0; box[g, 1] = i1; box[g, 2] = j0; box[g, 3] = j1; box[g, 4] = total
        total += (i1 - i0) * (j1 - j0)
    return total


@njit
def geom_fill(types, size, pos, mat, vel, box, xs, ys, z0, bz, vzg):
    """Underside of each geom over its footprint: ``bz[k]`` its height above
    the rest level [m] (+inf where the vertical line misses the geom),
    ``vzg[k]`` the vertical velocity of that underside point [m/s] from the
    geom's (linear, angular) velocity ``vel (G, 6)``."""
    for g in range(types.shape[0]):
        i0, i1, j0, j1, k0 = box[g, 0], box[g, 1], box[g, 2], box[g, 3], box[g, 4]
        w = i1 - i0
        for j in range(j0, j1):
            for i in range(i0, i1):
                k = k0 + (j - j0) * w + (i - i0)
                b = G.bottom_z(types[g], size[g], pos[g], mat[g], xs[i], ys[j])
                if b == math.inf:
                    bz[k] = math.inf
                    vzg[k] = 0.0
                    continue
                bz[k] = b - z0[j, i]
                rx = xs[i] - pos[g, 0]
                ry = ys[j] - pos[g, 1]
                vzg[k] = vel[g, 2] + vel[g, 3] * ry - vel[g, 4] * rx


@njit(fastmath=_FM, inline="always")
def _mass(xi, vi, lx, lv, s, sdot, fe, h, hm, den, kp, zp, kg, kc, zc, rc):
    """One mass: its forces at the start of the substep, then symplectic
    Euler with the ground viscosity implicit. ``s, sdot``: the carpet's
    height above the rest level and its velocity. Returns (x, v, push of the
    carpet on the mass)."""
    gap = xi - s
    c = kc * (rc - gap) - zc * (vi - sdot)
    c = max(c, 0.0) if gap < rc else 0.0
    f = fe + kp * lx + zp * lv - kg * xi + c
    vv = (vi + hm * f) * den
    return xi + h * vv, vv, c


@njit(fastmath=_FM)
def _pass(h, hm, den, kp, zp, kg, kc, zc, rc, xs, vs, xo, vo, z0, rz, rv, iy, ty, fext,
          rr, cb):
    """One substep of every mass from ``(xs, vs)`` into ``(xo, vo)``, row by
    row. A missing neighbour (free edge) is the mass itself, which gives that
    link no force. The carpet's push on each mass (``cb``, a row buffer) is
    spread onto the carpet rows ``rr (ny, m)`` with the y weights. Returns
    (sum of v², total push of the carpet [N])."""
    n, m = xs.shape
    ny = rz.shape[0]
    ss = 0.0
    cs = 0.0
    for j in range(n):
        jm = j - 1 if j > 0 else j
        jp = j + 1 if j < n - 1 else j
        xr = xs[j]; xu = xs[jm]; xd = xs[jp]
        vr = vs[j]; vu = vs[jm]; vd = vs[jp]
        j0 = iy[j]
        j1 = j0 + 1 if j0 + 1 < ny else j0
        wy = ty[j]
        wy0 = 1.0 - wy
        rz0 = rz[j0]; rz1 = rz[j1]; rv0 = rv[j0]; rv1 = rv[j1]
        zr = z0[j]; fer = fext[j]; xor = xo[j]; vor = vo[j]
        for i in range(1, m - 1):
            lx = xu[i] + xd[i] + xr[i - 1] + xr[i + 1] - 4.0 * xr[i]
            lv = vu[i] + vd[i] + vr[i - 1] + vr[i + 1] - 4.0 * vr[i]
            s = wy0 * rz0[i] + wy * rz1[i] - zr[i]
            sdot = wy0 * rv0[i] + wy * rv1[i]
            a, b, c = _mass(xr[i], vr[i], lx, lv, s, sdot, fer[i], h, hm, den, kp, zp, kg, kc, zc, rc)
            xor[i] = a
            vor[i] = b
            cb[i] = c
            ss += b * b
        for i in (0, m - 1):
            im = i - 1 if i > 0 else i
            ip = i + 1 if i < m - 1 else i
            lx = xu[i] + xd[i] + xr[im] + xr[ip] - 4.0 * xr[i]
            lv = vu[i] + vd[i] + vr[im] + vr[ip] - 4.0 * vr[i]
            s = wy0 * rz0[i] + wy * rz1[i] - zr[i]
            sdot = wy0 * rv0[i] + wy * rv1[i]
            a, b, c = _mass(xr[i], vr[i], lx, lv, s, sdot, fer[i], h, hm, den, kp, zp, kg, kc, zc, rc)
            xor[i] = a
            vor[i] = b
            cb[i] = c
            ss += b * b
        cs += _spread(rr[j0], rr[j1], cb, wy0, wy)
    return ss, cs


@njit(fastmath=_FM)
def _spread(r0, r1, cb, w0, w1):
    """Add the row of pushes ``cb`` to carpet rows ``r0, r1`` with weights
    ``w0, w1``; returns their sum."""
    s = 0.0
    for i in range(cb.shape[0]):
        c = cb[i]
        r0[i] += w0 * c
        r1[i] += w1 * c
        s += c
    return s


@njit(fastmath=_FM)
def _step_kernel(nsub, h, mass, kp, zp, kg, zg, kc, zc, rc, x, v, xw, vw, z0, rz, rv, iy, ty,
                 fext, box, bz, vzg, fk, facc, rr, cb):
    """``nsub`` substeps of ``h`` [s] from the state ``x, v (n, m)``,
    ping-ponging with the work arrays ``xw, vw``: after an odd count the new
    state is in ``xw, vw`` (the caller swaps them).

    Carpet below: rows ``rz, rv`` (:func:`carpet_rows`), row weights ``iy,
    ty``; its pushes are summed into ``rr (ny, m)`` (y-spread); ``cb (m,)`` a
    work row. ``fext (n, m)`` [N, up]. Geoms above: ``box``, ``bz``, ``vzg``
    (:func:`geom_boxes`, :func:`geom_fill`); ``fk`` a per-entry work buffer,
    ``facc`` the per-entry pushes summed over the substeps (down on the
    mass). A geom's push is computed from the state at the start of the
    substep and applied after the pass, exactly as if it were in the sum of
    forces (the update is linear in the force). Returns (sum of the final
    v², summed total push of the carpet [N])."""
    hm = h / mass
    den = 1.0 / (1.0 + h * zg / mass)
    dv = hm * den
    G_ = box.shape[0]
    ss = 0.0
    ctot = 0.0
    xs, vs, xo, vo = x, v, xw, vw
    for s in range(nsub):
        for g in range(G_):
            i0, i1, j0, j1, k0 = box[g, 0], box[g, 1], box[g, 2], box[g, 3], box[g, 4]
            w = i1 - i0
            for j in range(j0, j1):
                for i in range(i0, i1):
                    k = k0 + (j - j0) * w + (i - i0)
                    f = 0.0
                    gap = bz[k] - xs[j, i]
                    if gap < rc:
                        f = kc * (rc - gap) - zc * (vzg[k] - vs[j, i])
                        if f < 0.0:
                            f = 0.0
                    fk[k] = f
                    facc[k] += f
        ss, cs = _pass(h, hm, den, kp, zp, kg, kc, zc, rc, xs, vs, xo, vo, z0, rz, rv, iy, ty,
                       fext, rr, cb)
        ctot += cs
        for g in range(G_):
            i0, i1, j0, j1, k0 = box[g, 0], box[g, 1], box[g, 2], box[g, 3], box[g, 4]
            w = i1 - i0
            for j in range(j0, j1):
                for i in range(i0, i1):
                    f = fk[k0 + (j - j0) * w + (i - i0)]
                    if f != 0.0:
                        vo[j, i] -= dv * f
                        xo[j, i] -= h * dv * f
        xs, xo = xo, xs
        vs, vo = vo, vs
    return ss, ctot


@njit
def clear_boxes(box, a):
    """Zero ``a (n, m)`` over the footprints ``box``."""
    for g in range(box.shape[0]):
        for j in range(box[g, 2], box[g, 3]):
            for i in range(box[g, 0], box[g, 1]):
                a[j, i] = 0.0


@njit
def geom_wrench(box, facc, scale, xs, ys, pos, force, torque, fabove):
    """Per-geom force and torque about its centre [N, N m] from the summed
    pushes ``facc`` (times ``scale``): each push ``f`` acts down on a mass
    and up on the geom at that mass's (x, y). ``fabove (n, m)``, zero outside
    the footprints, receives the total (downward) push on each mass."""
    clear_boxes(box, fabove)
    for g in range(box.shape[0]):
        i0, i1, j0, j1, k0 = box[g, 0], box[g, 1], box[g, 2], box[g, 3], box[g, 4]
        w = i1 - i0
        F = 0.0; TX = 0.0; TY = 0.0
        for j in range(j0, j1):
            for i in range(i0, i1):
                f = scale * facc[k0 + (j - j0) * w + (i - i0)]
                if f == 0.0:
                    continue
                fabove[j, i] += f
                F += f
                TX += (ys[j] - pos[g, 1]) * f
                TY -= (xs[i] - pos[g, 0]) * f
        force[g, 0] = 0.0; force[g, 1] = 0.0; force[g, 2] = F
        torque[g, 0] = TX; torque[g, 1] = TY; torque[g, 2] = 0.0


# -- geoms ----------------------------------------------------------------

class Geoms(NamedTuple):
    """Vehicle geoms above the surface, as MuJoCo arrays: ``type (G,)`` the
    ``mjtGeom`` codes (sphere, capsule, ellipsoid, cylinder, box), ``size
    (G, 3)``, ``pos (G, 3)`` [m], ``mat (G, 9)`` row-major rotation (world =
    R local); optional ``vel (G, 3)`` linear or ``(G, 6)`` (linear, angular)
    world velocity [m/s, rad/s] for the collision damping."""

    type: np.ndarray
    size: np.ndarray
    pos: np.ndarray
    mat: np.ndarray
    vel: np.ndarray | None = None


def _as_geoms(geoms):
    if isinstance(geoms, dict):
        geoms = Geoms(geoms["type"], geoms["size"], geoms["pos"], geoms["mat"], geoms.get("vel"))
    elif not isinstance(geoms, Geoms):
        geoms = Geoms(*geoms)
    t = np.asarray(geoms.type).reshape(-1)
    if t.dtype.kind != "i":
        tf = np.asarray(t, float)
        if not np.all(tf == np.round(tf)):
            raise ValueError(f"geoms.type must hold integer mjtGeom codes, got {t!r}")
        t = tf
    t = np.ascontiguousarray(t, dtype=np.int64)
    n = t.shape[0]
    lut_ok = (t >= 0) & (t < _SIZE_LUT.shape[0])
    used = np.where(lut_ok, _SIZE_LUT[np.where(lut_ok, t, 0)], -1)
    if np.any(used < 0):
        bad = int(t[np.argmax(used < 0)])
        raise ValueError(f"geom type {bad} is invalid: valid codes are sphere {G.SPHERE}, "
                         f"capsule {G.CAPSULE}, ellipsoid {G.ELLIPSOID}, cylinder {G.CYLINDER}, "
                         f"box {G.BOX}")
    size = _geom_array("geoms.size", geoms.size, (n, 3))
    pos = _geom_array("geoms.pos", geoms.pos, (n, 3))
    mat = np.asarray(geoms.mat, dtype=np.float64)
    if mat.shape == (n, 3, 3):
        mat = mat.reshape(n, 9)
    mat = _geom_array("geoms.mat", mat, (n, 9))
    bad = ((size <= 0.0) & (_COLS < used[:, None])) | (size < 0.0)
    if bad.any():
        g = int(np.argwhere(bad)[0][0])
        raise ValueError(f"geoms.size[{g}] = {size[g].tolist()} is invalid for geom type "
                         f"{int(t[g])}: its first {int(used[g])} size(s) must be > 0 m")
    vel = np.zeros((n, 6))
    if geoms.vel is not None:
        gv = np.asarray(geoms.vel, dtype=np.float64)
        if gv.shape == (n, 3):
            vel[:, :3] = _geom_array("geoms.vel", gv, (n, 3))
        else:
            vel[:] = _geom_array("geoms.vel", gv, (n, 6))
    return t, size, pos, mat, vel


def _geom_array(name, a, shape):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != shape or not np.isfinite(a).all():
        return np.ascontiguousarray(v.finite_array(name, a, shape))
    return a


# -- model and state ------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RefinementModel:
    """Static part of a refinement surface. Arrays are read-only.

    ``shape (n, m)``: ``n`` rows along y at ``y[j]``, ``m`` columns along x at
    ``x[i]`` [m] (a chain: ``n == 1`` at the carpet's y). ``z0 (n, m)``: the
    rest level [m]. ``ix, tx (m,)``, ``iy, ty (n,)``: lower carpet index and
    bilinear weight of each column and row; ``xseg (nx,)``: columns
    ``xseg[k] <= i < xseg[k+1]`` lie between carpet columns k and k+1.
    ``mass`` [kg] of each mass.
    """

    params: RefinementParams
    dims: int
    mass: float
    x: np.ndarray
    y: np.ndarray
    dx: float
    dy: float
    z0: np.ndarray
    ix: np.ndarray
    tx: np.ndarray
    xseg: np.ndarray
    iy: np.ndarray
    ty: np.ndarray

    @property
    def shape(self) -> tuple:
        return self.z0.shape

    @property
    def n_masses(self) -> int:
        return self.z0.size

    @property
    def lam_max(self) -> float:
        return _modes.lam_max(self.shape)

    def stable_dt(self) -> float:
        """Stability bound [s], contacts above and below included."""
        return stable_dt(self.params, self.mass, self.shape)


class RefinementState:
    """Changing part: ``x (n, m)`` height above the rest level [m], ``v (n,
    m)`` vertical velocity [m/s], ``time`` [s]."""

    __slots__ = ("x", "v", "time")

    def __init__(self, x, v, time=0.0):
        self.x = x
        self.v = v
        self.time = time

    def copy(self) -> "RefinementState":
        return RefinementState(self.x.copy(), self.v.copy(), self.time)

    def copy_into(self, other: "RefinementState") -> None:
        np.copyto(other.x, self.x)
        np.copyto(other.v, self.v)
        other.time = self.time


def _axis_weights(coords, c0, cstep, nc):
    """Lower carpet index, weight, and the segment starts ``seg (nc,)``:
    points ``seg[k] <= i < seg[k+1]`` lie between carpet nodes k and k+1."""
    f = (coords - c0) / cstep
    i0 = np.clip(np.floor(f).astype(np.int64), 0, max(nc - 2, 0))
    t = np.clip(f - i0, 0.0, 1.0)
    seg = np.searchsorted(i0, np.arange(nc), side="left").astype(np.int64)
    return np.ascontiguousarray(i0), np.ascontiguousarray(t), seg


# -- the surface ----------------------------------------------------------

class RefinementSurface:
    """A refinement surface over a :class:`mjsoil.carpet.Carpet`.

    >>> soil = Carpet("dry_sand", extent=(0, 2.7, 0, 2.7), cell=0.1)
    >>> ref = RefinementSurface(soil, shape=(175, 175))   # the paper's set
    >>> force, torque = ref.step(1 / 150, geoms)          # geoms above
    >>> soil.f_ext[2] += ref.reaction_on_carpet           # before soil.step

    ``shape``: ``(n, m)`` masses (``n`` rows along y, ``m`` columns along x;
    ``(1, m)`` or ``(m,)`` over a 2D carpet), or an integer factor ``f``
    (``m = f (nx - 1) + 1`` so that every f-th mass sits on a carpet mass).
    The surface spans the carpet's nodes exactly, from its first to its last
    node on each axis; ``extent``, if given, must be that span, and a shape
    coarser than the carpet is refused. ``params``: :class:`RefinementParams`
    (default the paper's set). ``mass`` [kg] per mass (default
    :func:`default_mass`). ``rest_level``: None (the carpet's rest surface
    plus ``r_c``), a world height [m], or an (n, m) array.

    After :meth:`step`: ``reaction_on_carpet (ny, nx)`` [N, up] to add to the
    carpet's ``f_ext[2]`` (it sums to minus ``carpet_force`` [N], the
    carpet's total upward push on the surface); ``force_above (n, m)`` [N]
    the geoms' (downward) push on each mass; ``geom_force``,
    ``geom_torque (G, 3)`` [N, N m] on each geom, about its centre. All are
    averages over the substeps. ``f_ext (n, m)`` [N, up] is an external force
    on the masses; it persists between steps: overwrite it.
    """

    def __init__(self, carpet, shape=None, params: RefinementParams | None = None,
                 mass: float | None = None, rest_level=None, extent=None):
        from .carpet import Carpet
        if not isinstance(carpet, Carpet):
            raise ValueError(f"carpet must be an mjsoil.carpet.Carpet, got {type(carpet).__name__}")
        if params is None:
            params = RefinementParams()
        if not isinstance(params, RefinementParams):
            raise ValueError(f"params must be a RefinementParams, got {type(params).__name__}")
        self.carpet = carpet
        cm = carpet.model
        dims = cm.dims
        cx, cy = np.asarray(cm.x, float), np.asarray(cm.y, float)

        # span: exactly the carpet's nodes
        span = (cx[0], cx[-1]) if dims == 2 else (cx[0], cx[-1], cy[0], cy[-1])
        if extent is not None:
            ext = tuple(v.finite("extent", e) for e in extent)
            tol = 1e-9 * max(1.0, max(abs(s) for s in span))
            if len(ext) != len(span) or any(abs(a - b) > tol for a, b in zip(ext, span)):
                raise ValueError(
                    f"the refinement surface must cover the carpet exactly: extent {extent!r} "
                    f"does not match the carpet's nodes {tuple(float(s) for s in span)!r} "
                    f"({'(xmin, xmax)' if dims == 2 else '(xmin, xmax, ymin, ymax)'})")

        n, m = self._resolve_shape(shape, cm.nx, cm.ny, dims)
        xs = np.linspace(cx[0], cx[-1], m)
        ys = np.linspace(cy[0], cy[-1], n) if dims == 3 else cy[:1].copy()
        dx = float(xs[1] - xs[0])
        dy = float(ys[1] - ys[0]) if n > 1 else float(cm.dy)
        ix, tx, xseg = _axis_weights(xs, cx[0], cm.dx, cm.nx)
        if dims == 3:
            iy, ty, _ = _axis_weights(ys, cy[0], cm.dy, cm.ny)
        else:
            iy, ty = np.zeros(1, np.int64), np.zeros(1)

        if mass is None:
            mass = default_mass(params, (n, m))
        mass = v.positive("mass", mass, "kg")

        # the carpet's rest surface under each refinement mass
        crest = np.ascontiguousarray(cm.rest_z[-1])
        rz, rv = np.empty((cm.ny, m)), np.empty((cm.ny, m))
        carpet_rows(crest, np.zeros_like(crest), np.zeros_like(crest), xseg, tx, rz, rv)
        sb_rest, sd = np.empty((n, m)), np.empty((n, m))
        sample_carpet(rz, rv, iy, ty, np.zeros((n, m)), sb_rest, sd)
        if rest_level is None:
            z0 = sb_rest + params.r_c
        else:
            rl = np.asarray(rest_level, float)
            if rl.ndim == 0:
                z0 = np.full((n, m), v.finite("rest_level", rl))
            else:
                z0 = v.finite_array("rest_level", rl, (n, m)).copy()
        z0 = np.ascontiguousarray(z0)
        for a in (xs, ys, z0, ix, tx, xseg, iy, ty):
            a.setflags(write=False)
        self.model = RefinementModel(params=params, dims=dims, mass=mass, x=xs, y=ys,
                                     dx=dx, dy=dy, z0=z0, ix=ix, tx=tx, xseg=xseg, iy=iy, ty=ty)
        self._dt_stable = self.model.stable_dt()

        self.f_ext = np.zeros((n, m))
        self.force_above = np.zeros((n, m))
        self.carpet_force = 0.0
        self.reaction_on_carpet = np.zeros((cm.ny, cm.nx))
        self.geom_force = self.geom_torque = _NO_WRENCH
        self.last_substeps = 0
        self._crest = crest
        self._rz = np.empty((cm.ny, m))
        self._rv = np.empty((cm.ny, m))
        self._rr = np.zeros((cm.ny, m))
        self._cb = np.empty(m)
        self._xw = np.empty((n, m))
        self._vw = np.empty((n, m))
        self._nobox = np.zeros((0, 5), np.int64)
        self._last_box = self._nobox
        self._noflt = np.zeros(0)
        self.state = RefinementState(np.zeros((n, m)), np.zeros((n, m)))
        self.seat()
        self._pristine = self.state.copy()

    @staticmethod
    def _resolve_shape(shape, nx, ny, dims):
        if shape is None:
            shape = DEFAULT_FACTOR
        if isinstance(shape, (int, np.integer)) and not isinstance(shape, bool):
            f = v.positive_int("shape (refinement factor)", shape)
            return (1 if dims == 2 else f * (ny - 1) + 1), f * (nx - 1) + 1
        shape = tuple(shape)
        if dims == 2 and len(shape) == 1:
            shape = (1,) + shape
        if len(shape) != 2:
            raise ValueError(f"shape must be (n, m) or an integer factor, got {shape!r}")
        n = v.positive_int("shape[0] (rows along y)", shape[0])
        m = v.positive_int("shape[1] (columns along x)", shape[1])
        if dims == 2:
            if n != 1:
                raise ValueError(f"shape = {shape!r} is invalid over a 2D carpet (a chain): "
                                 f"the surface is 1 x m along x, valid n is 1")
        elif n < ny:
            raise ValueError(f"shape[0] = {n} rows is coarser than the carpet's {ny} rows: a "
                             f"refinement surface must be at least as dense, valid range [{ny}, inf)")
        if m < nx:
            raise ValueError(f"shape[1] = {m} columns is coarser than the carpet's {nx} columns: a "
                             f"refinement surface must be at least as dense, valid range [{nx}, inf)")
        return n, m

    # -- time stepping ---------------------------------------------------
    @property
    def dt_stable(self) -> float:
        """Stability bound of the surface [s] (:func:`stable_dt`)."""
        return self._dt_stable

    def substeps_for(self, dt: float) -> int:
        """Fewest equal substeps that keep each within SAFETY of the bound."""
        dt = v.positive("dt", dt, "s")
        return max(1, int(math.ceil(dt / (SAFETY * self._dt_stable) - 1e-12)))

    def step(self, dt: float, geoms=None, substeps: int | None = None):
        """Advance by ``dt`` [s] against the carpet's current surface and the
        geoms at their current poses (``geoms``: a :class:`Geoms`, a tuple
        ``(type, size, pos, mat[, vel])`` or a dict; None: no geoms). Returns
        ``(geom_force, geom_torque)``, each (G, 3) [N, N m], averaged over the
        substeps (also kept as attributes, with ``reaction_on_carpet``)."""
        dt, substeps, h = v.substeps(
            dt, substeps, self._dt_stable, "refinement surface",
            f"mass {self.model.mass:.4g} kg, lambda_max {self.model.lam_max:.5g}, "
            f"contacts included", SAFETY)
        self._advance(h, substeps, geoms)
        return self.geom_force, self.geom_torque

    def _carpet_rows(self):
        cm, cs = self.carpet.model, self.carpet.state
        carpet_rows(self._crest, cs.u[2, -1], cs.vel[2, -1],
                    self.model.xseg, self.model.tx, self._rz, self._rv)

    def _below(self):
        """Carpet under each mass: height above the rest level, velocity (n, m)."""
        self._carpet_rows()
        md = self.model
        sb, sd = np.empty(md.shape), np.empty(md.shape)
        sample_carpet(self._rz, self._rv, md.iy, md.ty, md.z0, sb, sd)
        return sb, sd

    def _advance(self, h: float, substeps: int, geoms=None) -> None:
        """``substeps`` steps of ``h`` [s], unchecked against the bound."""
        md, p, s = self.model, self.model.params, self.state
        self._carpet_rows()
        if geoms is not None:
            t, size, pos, mat, vel = _as_geoms(geoms)
            ng = t.shape[0]
            box = np.zeros((ng, 5), np.int64)
            # a geom whose lowest point stays out of every mass's reach is skipped
            reach = np.array([p.r_c, h * substeps])
            total = geom_boxes(t, size, pos, mat, md.x[0], md.dx, md.shape[1],
                               md.y[0], md.dy, md.shape[0], s.x, s.v, md.z0, reach, box)
            bz = np.empty(total)
            vzg = np.empty(total)
            geom_fill(t, size, pos, mat, vel, box, md.x, md.y, md.z0, bz, vzg)
            fk = np.empty(total)
            facc = np.zeros(total)
        else:
            ng = 0
            box, bz, vzg, fk, facc = self._nobox, self._noflt, self._noflt, self._noflt, self._noflt
        self._rr[:] = 0.0
        ss, ctot = _step_kernel(substeps, h, md.mass, p.k_p, p.z_p, p.k_g, p.z_g, p.k_c, p.z_c,
                                p.r_c, s.x, s.v, self._xw, self._vw, md.z0, self._rz, self._rv,
                                md.iy, md.ty, self.f_ext, box, bz, vzg, fk, facc,
                                self._rr, self._cb)
        if substeps % 2 == 1:
            # the new state is in the work arrays: swap them in
            s.x, self._xw = self._xw, s.x
            s.v, self._vw = self._vw, s.v
        scale = 1.0 / substeps
        self.carpet_force = ctot * scale
        rows_to_carpet(self._rr, scale, md.xseg, md.tx, self.reaction_on_carpet)
        clear_boxes(self._last_box, self.force_above)
        self._last_box = box
        if ng:
            self.geom_force = np.zeros((ng, 3))
            self.geom_torque = np.zeros((ng, 3))
            geom_wrench(box, facc, scale, md.x, md.y, pos, self.geom_force, self.geom_torque,
                        self.force_above)
        else:
            self.geom_force = self.geom_torque = _NO_WRENCH
        s.time += h * substeps
        self.last_substeps = substeps
        if not math.isfinite(ss) or math.sqrt(ss / md.n_masses) > V_DIVERGED:
            self._diverged(h)

    def _diverged(self, h: float):
        from .carpet import SoilDivergenceError
        s = self.state
        bad = ~np.isfinite(s.v) | (np.abs(s.v) > V_DIVERGED)
        j, i = (int(a) for a in np.argwhere(bad)[0]) if bad.any() else \
            np.unravel_index(int(np.argmax(np.abs(s.v))), s.v.shape)
        md = self.model
        raise SoilDivergenceError(
            f"refinement surface diverged at t = {s.time:.4f} s: mass (row {j}, col {i}) at "
            f"x = {md.x[i]:.3f} m, y = {md.y[j]:.3f} m has speed {s.v[j, i]:.3g} m/s. Substep "
            f"{h:.3g} s vs stability bound {self._dt_stable:.3g} s; |f_ext| max "
            f"{np.abs(self.f_ext).max():.3g} N")

    # -- state -----------------------------------------------------------
    def seat(self) -> None:
        """Put every mass at rest at its own equilibrium between its ground
        link and the carpet's *current* surface below it (no neighbour
        forces): ``x = 0`` where the rest level is at least ``r_c`` above the
        carpet (to 1e-12 m), else ``x = k_c (s + r_c - z0) / (k_g + k_c)``."""
        p = self.model.params
        sb, _ = self._below()
        lift = sb + p.r_c                       # x at which the gap is r_c
        lift[np.abs(lift) < 1e-12] = 0.0        # rounding of z0 - r_c: exactly resting
        if p.k_g + p.k_c > 0.0:
            x = np.where(lift > 0.0, p.k_c * lift / (p.k_g + p.k_c), 0.0)
        else:
            x = np.maximum(lift, 0.0)
        self.state.x[:] = x
        self.state.v[:] = 0.0

    def reset(self) -> None:
        """Back to the state at construction (external force cleared)."""
        self._pristine.copy_into(self.state)
        self.f_ext[:] = 0.0

    def snapshot(self) -> RefinementState:
        return self.state.copy()

    def restore(self, snap: RefinementState) -> None:
        snap.copy_into(self.state)

    # -- queries ---------------------------------------------------------
    @property
    def shape(self) -> tuple:
        return self.model.shape

    def surface(self) -> np.ndarray:
        """Current height of every mass, (n, m) [m] (a copy)."""
        return self.model.z0 + self.state.x

    def displacement(self) -> np.ndarray:
        """Height above the rest level, (n, m) [m] (a copy)."""
        return self.state.x.copy()

    def height(self, x, y=None) -> np.ndarray:
        """Surface height [m] at points (x, y) [m], bilinear between masses
        (over a chain: along x only, ``y`` is ignored)."""
        md = self.model
        z = self.surface()
        n, m = md.shape
        x = np.asarray(x, float)
        fx = np.clip((x - md.x[0]) / md.dx, 0.0, m - 1.000001)
        i0 = fx.astype(int); tx = fx - i0
        if n == 1:
            row = z[0]
            return row[i0] * (1 - tx) + row[i0 + 1] * tx
        y = np.asarray(y, float)
        fy = np.clip((y - md.y[0]) / md.dy, 0.0, n - 1.000001)
        j0 = fy.astype(int); ty = fy - j0
        return ((z[j0, i0] * (1 - tx) + z[j0, i0 + 1] * tx) * (1 - ty)
                + (z[j0 + 1, i0] * (1 - tx) + z[j0 + 1, i0 + 1] * tx) * ty)

    def momentum(self) -> float:
        """Total vertical momentum of the masses [kg m/s]."""
        return self.model.mass * float(self.state.v.sum())

    def kinetic_energy(self) -> float:
        return 0.5 * self.model.mass * float((self.state.v ** 2).sum())

    def energy(self) -> float:
        """Kinetic plus elastic energy [J]: neighbour and ground links, and
        the collisions with the carpet's current surface (geoms not
        included)."""
        p, s = self.model.params, self.state
        sb, _ = self._below()
        x = s.x
        e = self.kinetic_energy() + 0.5 * p.k_g * float((x * x).sum())
        e += 0.5 * p.k_p * float((np.diff(x, axis=1) ** 2).sum() + (np.diff(x, axis=0) ** 2).sum())
        pen = np.maximum(p.r_c - (x - sb), 0.0)
        return e + 0.5 * p.k_c * float((pen * pen).sum())

    def modes(self) -> "_modes.ModalAnalysis":
        """The modal analysis of this surface (:mod:`mjsoil.modes`)."""
        return _modes.analyse(self.model.shape, self.model.params, self.model.mass)


# -- the paper's configuration --------------------------------------------

@dataclass(frozen=True, eq=False)
class PaperConfiguration:
    """The paper's refinement run (§7.2c, Fig. 15; §8): a 28 x 28 carpet,
    175 x 175 refinement masses with the paper's set, sampled at 150 Hz."""

    carpet: object
    surface: RefinementSurface
    dt: float
    substeps: int


def paper_configuration(cell: float = 0.1, preset="dry_sand") -> PaperConfiguration:
    """The paper's set at 150 Hz on 175 x 175 masses over a 28 x 28 carpet
    of ``cell`` [m] (default 0.1 m: a 2.7 m square, refinement spacing
    15.5 mm). Mass: :func:`default_mass`, 3.317 g (highest mode critically
    damped as sampled at 150 Hz); the bound is 11.6 ms with both contacts,
    so it runs in one substep per 6.67 ms sample (57 % of the bound)."""
    from .carpet import Carpet
    cell = v.positive("cell", cell, "m")
    span = cell * (PAPER_CARPET[0] - 1)
    carpet = Carpet(preset, extent=(0.0, span, 0.0, span), cell=cell)
    surf = RefinementSurface(carpet, shape=PAPER_SHAPE, params=RefinementParams())
    return PaperConfiguration(carpet=carpet, surface=surf, dt=PAPER_DT,
                              substeps=surf.substeps_for(PAPER_DT))
