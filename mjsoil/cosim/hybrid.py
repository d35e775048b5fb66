"""Carpet + agglomerate patch: grains only where the soil breaks (DESIGN §4,
issue #13 item 5), behind ``mjsoil.attach(..., grains=region)``.

The scene is a carpet (:class:`~mjsoil.cosim.coupler.SoilCoupling`) with an
agglomerate patch (:class:`~mjsoil.grains.Agglomerate`) laid into it, e.g.
the edge of a bank that a rover climbs and crumbles.

**The joint (what was chosen, and why).** The grains rest *on* the carpet:
under the patch the carpet's terrain is lowered to leave room for them
(terrain under the box = ``min(terrain, top - depth)``, ``top`` the patch's
top, by default the terrain's highest point in the box; the pit's sides
slope at 45 deg out of the box), and the carpet's
surface is the grains' floor. That is the paper's own picture of a soil of
two layers (a plastic carpet under, grains over) and it needs no new law:
each grain touches the carpet's surface height field under it (bilinear in
the surface masses' heights) through the same thresholded visco-elastic
collision as a geom: its spring the gradient of ``k (r - gap)^2 / 2``
(``gap`` the grain centre's height over the surface: a potential, so energy
is kept where the surface's slope jumps between cells), its damping along
the surface's normal, with a friction capped at ``mu f`` against the surface's
velocity (viscous, or a stick-slip spring where the grains have a
tangential stiffness; see ``kt_floor``). The vertical part of the force's exact opposite is shared among
the four surface masses under the grain (bilinear weights, summing to one)
as an external force on them: the carpet carries the grains' weight and is
marked by what presses them. The horizontal part is taken by the carpet's
anchors (the carpet is horizontally rigid for the grains, as its height
field is; its horizontal give under a grain is small against the grains'
own): it is
reported as :attr:`HybridCoupling.anchor_force`, so every force still has
its exact opposite somewhere (grains, carpet masses, bodies, the fixed
world). Grains that leave the patch (falling off the bank edge) land on the
carpet wherever they fall: the carpet under the grains' bounding box (plus a
margin) is kept awake, whatever the bodies do.

**One physics step** (DESIGN §3): ``mj_step1`` -> the grains' substeps (from
their stability bound with the contact's stiffness): at each, the coupled
geoms moved on by their velocity (as the carpet coupler does), the geom
contacts (:func:`mjsoil.cosim.grain_coupler.geom_contacts`) and the carpet
floor contacts (:func:`floor_contacts`) at the carpet's surface of the step's
start, then the grains advance -> the mean of the grains' forces on the
carpet and on the bodies over the substeps -> the carpet's own step (its
contacts with the geoms, the grains' load as the vertical external force on
its masses) -> ``xfrc_applied`` = user + carpet wrench + grain wrench ->
``mj_step2``. Per physics step the grains' impulse on the carpet and the
carpet's on the grains are exactly opposite, and so are the bodies'.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import _validate as v
from .._numba import NO_REFCOUNT, njit
from ..grains import Agglomerate
from ..grains import presets as _gpresets
from ..grains.agglomerate import SAFETY as GRAIN_SAFETY
from ..soil import terrain as _terrain
from ..soil.carpet import SoilDivergenceError
from .grain_coupler import GrainCoupling, geom_contacts

#: default patch thickness [m] under its top, grain preset and radius [m]
DEPTH = 0.06
PRESET = "agglomerate_2b"
RADIUS = 0.01
#: [s] the patch settles on the carpet before it is handed to the user
SETTLE = 0.4
#: carpet cells kept awake around the grains' bounding box
AWAKE_MARGIN = 3
#: [s] of simulated time between two energy checks (as the carpet's)
ENERGY_CHECK_PERIOD = 2.0


@njit(**NO_REFCOUNT)
def floor_contacts(pos, vel, rad, x0, y0, dx, dy, zs, vs, k, c, mu, gt, kt, hist, h, f_ext,
                   f_carpet, anchor):
    """Grains on the carpet's surface, a height field.

    ``zs`` (ny, nx) [m] the surface masses' heights on the grid nodes
    ``(x0 + i dx, y0 + j dy)``, ``vs`` (3, ny, nx) [m/s] their velocities.
    A grain ``i`` (``pos``, ``vel`` (n, 3) [m], [m/s], radius ``rad`` [m])
    over the grid with ``gap = z - z_s < r`` (``z_s`` bilinear under it) is
    pushed along the surface's normal ``n`` by ``f = max(0, k (r - gap) |m|
    - c v_n)`` [N] (``m = (-dz_s/dx, -dz_s/dy, 1)``: the spring is the
    gradient of ``k (r - gap)^2 / 2``, conservative; ``k`` [N/m], ``c``
    [N s/m], ``v_n`` the speed along ``n`` relative to the surface) and
    dragged against its sliding on the surface ``v_t``: ``kt = 0``, by
    ``min(gt |v_t|, mu f)`` [N] (it creeps); ``kt > 0`` [N/m], by the
    elasto-plastic tangential spring (``hist`` (n, 3) [m] the stretch of
    each grain, grown by ``v_t h`` over the substep ``h`` [s], turned into
    the tangent plane; the spring capped at ``mu f``, slipping there, the
    damping ``gt v_t`` added while it sticks, the sum capped at ``mu f``:
    Cundall–Strack; stiction). Adds the force on each grain to
    ``f_ext`` (n, 3) [N]; the vertical force's opposite, split with the
    bilinear weights, to ``f_carpet`` (ny, nx) [N] (along z); the friction's
    opposite to ``anchor`` (3,) [N]. Returns the grains in contact."""
    ny, nx = zs.shape
    cnt = 0
    for g in range(pos.shape[0]):
        fx = (pos[g, 0] - x0) / dx
        fy = (pos[g, 1] - y0) / dy
        if fx < 0.0 or fy < 0.0 or fx > nx - 1 or fy > ny - 1:
            continue                        # off the carpet: the box's walls hold it
        i = min(int(fx), nx - 2)
        j = min(int(fy), ny - 2)
        a = fx - i
        b = fy - j
        w00 = (1.0 - a) * (1.0 - b); w01 = a * (1.0 - b)
        w10 = (1.0 - a) * b; w11 = a * b
        h = w00 * zs[j, i] + w01 * zs[j, i + 1] + w10 * zs[j + 1, i] + w11 * zs[j + 1, i + 1]
        gap = pos[g, 2] - h
        if gap >= rad[g]:
            hist[g, 0] = hist[g, 1] = hist[g, 2] = 0.0
            continue
        # the surface's slope under the grain (the bilinear patch's gradient):
        # the spring is the gradient of U = k (r - gap)^2 / 2 in the grain's
        # position and the node heights (conservative: the potential is
        # continuous across cells, though the slope is not), so along
        # m = (-h_x, -h_y, 1); the damping acts along the unit normal
        hx = ((1.0 - b) * (zs[j, i + 1] - zs[j, i]) + b * (zs[j + 1, i + 1] - zs[j + 1, i])) / dx
        hy = ((1.0 - a) * (zs[j + 1, i] - zs[j, i]) + a * (zs[j + 1, i + 1] - zs[j, i + 1])) / dy
        mm = math.sqrt(1.0 + hx * hx + hy * hy)
        nx_, ny_, nz_ = -hx / mm, -hy / mm, 1.0 / mm
        sx = w00 * vs[0, j, i] + w01 * vs[0, j, i + 1] + w10 * vs[0, j + 1, i] + w11 * vs[0, j + 1, i + 1]
        sy = w00 * vs[1, j, i] + w01 * vs[1, j, i + 1] + w10 * vs[1, j + 1, i] + w11 * vs[1, j + 1, i + 1]
        sz = w00 * vs[2, j, i] + w01 * vs[2, j, i + 1] + w10 * vs[2, j + 1, i] + w11 * vs[2, j + 1, i + 1]
        rx, ry, rz = vel[g, 0] - sx, vel[g, 1] - sy, vel[g, 2] - sz
        vn = rx * nx_ + ry * ny_ + rz * nz_
        f = k * (rad[g] - gap) * mm - c * vn          # along the unit normal
        if f <= 0.0:
            hist[g, 0] = hist[g, 1] = hist[g, 2] = 0.0
            continue
        cnt += 1
        tx, ty, tz = rx - vn * nx_, ry - vn * ny_, rz - vn * nz_
        vt = math.sqrt(tx * tx + ty * ty + tz * tz)
        ox = 0.0
        oy = 0.0
        oz = 0.0
        if kt > 0.0:
            xi = hist[g]
            xn = xi[0] * nx_ + xi[1] * ny_ + xi[2] * nz_
            xi[0] += h * tx - xn * nx_
            xi[1] += h * ty - xn * ny_
            xi[2] += h * tz - xn * nz_
            # Cundall-Strack: the spring alone is capped at mu f (it slips,
            # its stretch follows the cap); the damping acts only while it
            # sticks, the sum capped again. (Capping spring + damping and
            # setting the stretch from it stores up to gt |v_t| in the spring,
            # which then pushes a reversing grain: energy from nowhere.)
            cap = mu * f
            sp = kt * math.sqrt(xi[0] * xi[0] + xi[1] * xi[1] + xi[2] * xi[2])
            if sp > cap:                              # slips
                sc = cap / sp
                xi[0] *= sc; xi[1] *= sc; xi[2] *= sc
                ox, oy, oz = kt * xi[0], kt * xi[1], kt * xi[2]
            else:                                     # sticks
                ox = kt * xi[0] + gt * tx
                oy = kt * xi[1] + gt * ty
                oz = kt * xi[2] + gt * tz
                on = math.sqrt(ox * ox + oy * oy + oz * oz)
                if on > cap:
                    sc = cap / on
                    ox, oy, oz = ox * sc, oy * sc, oz * sc
        elif vt > 0.0 and gt > 0.0:
            ft = gt * vt
            if ft > mu * f:
                ft = mu * f
            ox, oy, oz = ft * tx / vt, ft * ty / vt, ft * tz / vt
        gx, gy, gz = f * nx_ - ox, f * ny_ - oy, f * nz_ - oz   # on the grain
        f_ext[g, 0] += gx
        f_ext[g, 1] += gy
        f_ext[g, 2] += gz
        # the opposite: vertical on the four masses, horizontal on the anchors
        anchor[0] -= gx
        anchor[1] -= gy
        f_carpet[j, i] -= w00 * gz
        f_carpet[j, i + 1] -= w01 * gz
        f_carpet[j + 1, i] -= w10 * gz
        f_carpet[j + 1, i + 1] -= w11 * gz
    return cnt


def check_region(region, extent, cell: float) -> tuple:
    """``region`` as ``(xmin, xmax, ymin, ymax, zmax or None)`` [m], inside
    the carpet's ``extent`` (xmin, xmax, ymin, ymax) [m], at least two cells
    across: else a ValueError naming the region and the valid range."""
    try:
        r = [float(a) for a in region]
    except (TypeError, ValueError):
        raise ValueError(f"grains = {region!r} is invalid: give a box (xmin, xmax, ymin, ymax"
                         f"[, zmax]) in m") from None
    if len(r) not in (4, 5) or not all(math.isfinite(a) for a in r):
        raise ValueError(f"grains = {region!r} is invalid: give a box (xmin, xmax, ymin, ymax"
                         f"[, zmax]) of finite numbers in m")
    x0, x1, y0, y1 = r[:4]
    for name, lo, hi in (("x", x0, x1), ("y", y0, y1)):
        if not hi > lo:
            raise ValueError(f"grains = {tuple(r)} is invalid: the box is empty or inverted "
                             f"along {name} ({name}min = {lo:.4g} m, {name}max = {hi:.4g} m); "
                             f"need {name}max > {name}min")
        if hi - lo < 2 * cell:
            raise ValueError(f"grains = {tuple(r)} is invalid: the box is {hi - lo:.4g} m "
                             f"along {name}, less than two soil cells ({2 * cell:.4g} m)")
    ex = extent
    if x0 < ex[0] or x1 > ex[1] or y0 < ex[2] or y1 > ex[3]:
        raise ValueError(f"grains = {tuple(r)} is invalid: the box must lie inside the soil, "
                         f"x in [{ex[0]:.4g}, {ex[1]:.4g}] m, y in [{ex[2]:.4g}, {ex[3]:.4g}] m")
    return (x0, x1, y0, y1, r[4] if len(r) == 5 else None)


def patch_terrain(terrain: _terrain.Terrain, box, top: float, depth: float) -> _terrain.Terrain:
    """``terrain`` with room for the patch: inside ``box`` (xmin, xmax, ymin,
    ymax) [m] the surface is ``min(surface, top - depth)`` [m] (``top`` a
    height [m] or a callable ``(x, y) -> z`` [m]), out of it rising at 45 deg
    back to the surface."""
    x0, x1, y0, y1 = box
    base = terrain.height_fn
    top_fn = top if callable(top) else (lambda x, y: top)

    def fn(x, y):
        z = base(x, y)
        # the pit's sides slope at 45 deg from the box's edges (a grain
        # against them feels a normal of moderate slope, not a wall)
        out = np.maximum(np.maximum(x0 - x, x - x1), np.maximum(y0 - y, y - y1))
        return np.minimum(z, top_fn(x, y) - depth + np.maximum(out, 0.0))

    return _terrain.Terrain(f"{terrain.name}+patch", fn, terrain.depth_source,
                            dict(terrain.params, patch=dict(
                                box=list(box), top="terrain" if callable(top) else top,
                                depth=depth)))


def patch_grains(kinds, fractions, box, floor_fn, top: float, gravity: float, seed: int = 0,
                 walls: float = 0.3) -> Agglomerate:
    """An agglomerate filling ``box`` (xmin, xmax, ymin, ymax) [m] from the
    floor ``floor_fn(x, y)`` [m] up to ``top`` [m] (a height or a callable), on the hex lattice of
    :meth:`Agglomerate.bed` (every lattice grain wholly between floor and
    top), walled ``walls`` m around the box, its own floor well under the
    lowest ground (the carpet is the grains' floor)."""
    x0, x1, y0, y1 = box
    xs, ys = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
    zmin = float(np.min(floor_fn(xs, ys)))
    top_fn = top if callable(top) else (lambda x, y: np.full(np.shape(x), top))
    top = float(np.max(top_fn(xs, ys)))
    if not top > zmin:
        raise ValueError(f"the patch's top {top:.4g} m lies under its floor {zmin:.4g} m")
    bed = Agglomerate.bed(kinds, dims=3, extent=(x0, x1, y0, y1), depth=top - zmin,
                          fractions=fractions, seed=seed, floor=zmin)
    p, r = bed.pos, bed.rad
    keep = ((p[:, 2] - r >= floor_fn(p[:, 0], p[:, 1]) - 1e-9)
            & (p[:, 2] + r <= top_fn(p[:, 0], p[:, 1]) + 1e-9))
    if keep.sum() < 2:
        raise ValueError(f"the patch box {tuple(box)} with top {top:.4g} m holds no grain of "
                         f"radius {r.max():.4g} m: make it thicker (depth) or the grains smaller")
    lo = np.array([x0 - walls, y0 - walls, zmin - walls])
    hi = np.array([x1 + walls, y1 + walls, top + walls])
    return Agglomerate(kinds, p[keep], lo, hi, typ=bed.typ[keep], gravity=gravity)


def floor_stiffness(k: float, carpet_model) -> float:
    """The floor contact's stiffness [N/m] along its normal on the
    steepest part of the carpet's rest surface: ``k (1 + |grad z_s|^2)``
    (:func:`floor_contacts`' spring is ``k (r - gap)`` along
    ``(-grad z_s, 1)``)."""
    z = carpet_model.rest_z[-1]
    gx = np.diff(z, axis=1) / carpet_model.dx if z.shape[1] > 1 else np.zeros(1)
    gy = np.diff(z, axis=0) / carpet_model.dy if z.shape[0] > 1 else np.zeros(1)
    return k * (1.0 + float(np.max(gx ** 2, initial=0.0)) + float(np.max(gy ** 2, initial=0.0)))


def grain_substep(dt: float, agglomerate: Agglomerate, k: float) -> tuple[int, float]:
    """(count, length [s]) of the grains' substeps in a physics step ``dt``
    [s] with contacts of stiffness ``k`` [N/m] recomputed at each."""
    n = max(1, int(math.ceil(dt / (GRAIN_SAFETY * agglomerate.stable_dt(k)) - 1e-12)))
    return n, dt / n


class HybridCoupling:
    """A carpet coupling ``carpet`` (:class:`SoilCoupling`) with an
    agglomerate patch ``grains`` (a :class:`GrainCoupling` of the same
    model and geoms) resting on it; see the module docstring. Made by
    :func:`attach_hybrid`.

    After a step: :attr:`grain_wrench` (nbody, 6) the grains' force and
    torque on each body [N, N m] (about ``xipos``, mean over the physics
    step), :attr:`carpet_load` (ny, nx) the grains' vertical force on each
    carpet surface mass [N], :attr:`anchor_force` (3,) the grains' friction
    taken by the carpet's anchors [N], :attr:`grain_force` (3,) the mean
    total force on the grains from bodies and carpet (gravity excluded) [N].
    """

    def __init__(self, carpet, grains: GrainCoupling, *, report=None):
        self.model, self.data = carpet.model, carpet.data
        self.carpet, self.grains, self.soil = carpet, grains, grains.soil
        cm = carpet.carpet.model
        ag = self.soil
        kind = ag.kinds[0]
        self.k_floor, self.c_floor = kind.stiffness, kind.damping
        self.mu_floor, self.gt_floor = kind.friction, kind.tangential_damping
        #: [N/m] the floor's tangential (stick-slip) spring: the grains' own
        #: (0 for the agglomerate presets: the viscous law, which creeps).
        #: Known gap: with 2/7 of the normal stiffness on an agglomerate_2b
        #: patch the settled patch gained energy (KE 1e-3 J, drifting
        #: 5 mm/s on a frozen floor, measured; the viscous law: 4e-8 J, no
        #: drift), cause not found yet; so a pushed patch creeps over its
        #: floor as a block where stiction would hold it
        self.kt_floor = kind.tangential_stiffness
        self._fhist = np.zeros((ag.n, 3))
        dt = self.model.opt.timestep
        self.substeps, self.h = grain_substep(dt, ag, max(grains.k, floor_stiffness(
            self.k_floor, cm)))
        self._x0, self._y0, self._dx, self._dy = float(cm.x[0]), float(cm.y[0]), cm.dx, cm.dy
        self._nx, self._ny = cm.nx, cm.ny
        self.carpet_load = np.zeros((cm.ny, cm.nx))
        self.anchor_force = np.zeros(3)
        self.grain_force = np.zeros(3)
        self.grain_wrench = np.zeros((self.model.nbody, 6))
        self.floor_contacts = 0
        self._load = np.zeros((cm.ny, cm.nx))
        self._wr = np.zeros((self.model.nbody, 6))
        self._anchor = np.zeros(3)
        self._gpos = np.zeros((len(grains.geoms), 3))
        self._gvel = np.zeros((len(grains.geoms), 3))
        # the grains' load reaches the carpet through its vertical external
        # force hook (the one the refinement surface uses), also on masses
        # out of any geom's contact
        carpet._ipar[3] = 1
        # the carpet's own energy check does not know the grains' work on it:
        # this coupling checks both together (check_energy)
        carpet._check_every = 1 << 62
        self._check_every = max(1, int(round(ENERGY_CHECK_PERIOD / dt)))
        self._unchecked = 0
        self.grain_work = 0.0
        self.report = dict(report or {})
        self.report.update(grain_substeps=self.substeps)
        self._pristine = None

    # -- stepping ----------------------------------------------------------
    def _awake(self) -> None:
        """The carpet under the grains (their bounding box, a margin of
        AWAKE_MARGIN cells) is integrated every step."""
        p = self.soil.pos
        m = AWAKE_MARGIN
        i0 = int(math.floor((p[:, 0].min() - self._x0) / self._dx)) - m
        i1 = int(math.ceil((p[:, 0].max() - self._x0) / self._dx)) + 1 + m
        j0 = int(math.floor((p[:, 1].min() - self._y0) / self._dy)) - m
        j1 = int(math.ceil((p[:, 1].max() - self._y0) / self._dy)) + 1 + m
        self.carpet.awake[0] = (max(j0, 0), min(j1, self._ny), max(i0, 0), min(i1, self._nx))

    def _geom_velocity(self) -> None:
        d, g = self.data, self.grains
        b = g._gbody
        r = g._rootid[b]
        w = d.cvel[b, :3]
        lin = d.cvel[b, 3:]
        np.take(d.geom_xpos, g.geoms, axis=0, out=self._gpos)
        self._gvel[:] = lin + np.cross(w, self._gpos - d.subtree_com[r])

    def _grain_substeps(self, with_bodies: bool) -> None:
        """The grains' part of one physics step (after ``mj_step1``):
        contacts with the geoms and the carpet's surface at each substep,
        their means into :attr:`grain_wrench` and :attr:`carpet_load`."""
        g, ag, cs = self.grains, self.soil, self.carpet.carpet
        st = cs.state
        # the carpet under the grains (the awake rectangle): its surface
        # moves on at its velocity through the substeps (as the geoms do),
        # so the grains press the carpet where it will be, not a step late
        # (a step's lag is a negative damping k dt that out-weighs the
        # contact's own and keeps grains rattling on a settled carpet)
        self._awake()
        j0, j1, i0, i1 = (int(a) for a in self.carpet.awake[0])
        zs0 = np.ascontiguousarray(cs.model.rest_z[-1, j0:j1, i0:i1] + st.u[2, -1, j0:j1, i0:i1])
        vs = np.ascontiguousarray(st.vel[:, -1, j0:j1, i0:i1])
        zs = np.empty_like(zs0)
        load = np.zeros_like(zs0)
        xr, yr = self._x0 + i0 * self._dx, self._y0 + j0 * self._dy
        self._load[:] = 0.0
        self._wr[:] = 0.0
        self._anchor[:] = 0.0
        fsum = np.zeros(3)
        if with_bodies:
            self._geom_velocity()
            np.take(self.data.geom_xmat, g.geoms, axis=0, out=g._gmat)
        n_floor = 0
        for s in range(self.substeps):
            ag.f_ext[:] = 0.0
            if with_bodies:
                np.add(self._gpos, self._gvel * (s * self.h), out=g._gpos)
                g.contacts = geom_contacts(
                    g._gtype, g._gsize, g._gbody, g._rootid, g._gpos, g._gmat,
                    self.data.xipos, self.data.cvel, self.data.subtree_com, ag.pos, ag.vel,
                    ag.rad, g.k, g.z, g.mu, g.gt, g.kt, g._hist, self.h, g._axes, ag.f_ext,
                    self._wr, g.geom_contacts)
            np.multiply(vs[2], s * self.h, out=zs)
            zs += zs0
            n_floor = floor_contacts(ag.pos, ag.vel, ag.rad, xr, yr, self._dx,
                                     self._dy, zs, vs, self.k_floor, self.c_floor,
                                     self.mu_floor, self.gt_floor, self.kt_floor,
                                     self._fhist, self.h, ag.f_ext, load, self._anchor)
            fsum += ag.f_ext.sum(axis=0)
            ag.step(self.h, 1)
        inv = 1.0 / self.substeps
        self.grain_wrench[:] = self._wr * inv
        self._load[j0:j1, i0:i1] = load
        self.carpet_load[:] = self._load * inv
        self.anchor_force[:] = self._anchor * inv
        self.grain_force[:] = fsum * inv
        self.floor_contacts = n_floor

    def step(self, n: int = 1) -> None:
        """``n`` physics steps of the model, the carpet and the grains."""
        n = v.positive_int("n", n)
        m, d, c = self.model, self.data, self.carpet
        bodies = c._soil_bodies
        gb = self.grains._bodies
        for _ in range(n):
            mujoco.mj_step1(m, d)
            user_g = d.xfrc_applied[gb].copy()
            self._grain_substeps(True)
            c.bias[:] = self.carpet_load
            uz0 = c.carpet.state.u[2, -1].copy()
            # the carpet's step: xfrc_applied = user + carpet wrench
            c._compiled(1, False, False)
            try:
                d.xfrc_applied[gb] += self.grain_wrench[gb]
                mujoco.mj_step2(m, d)
            finally:
                d.xfrc_applied[bodies] = c._user_xfrc
                d.xfrc_applied[gb] = user_g
            c.after_step2()
            self.grain_work += float((self.carpet_load * (c.carpet.state.u[2, -1] - uz0)).sum())
            self._unchecked += 1
            if self._unchecked >= self._check_every:
                self._unchecked = 0
                self.check_energy()

    def check_energy(self) -> None:
        """The carpet's passive-soil check with the grains' work on it
        counted: its mechanical energy may grow only by the work of the
        bodies and of the grains' load on it (within the carpet's
        ``work_limit``); the grains' kinetic energy stays bounded by the
        bodies' and gravity's work (checked by the grain kernel's speed
        limit). SoilDivergenceError otherwise."""
        c = self.carpet
        gain = c.carpet.mechanical_energy() - c._soil_e0
        given = -c.soil_work + self.grain_work
        if gain > given + c.work_limit:
            raise SoilDivergenceError(
                f"the carpet's energy grew by {gain:.3g} J by t = {self.data.time:.3f} s, more "
                f"than the {given:.3g} J the bodies and the grains did on it (limit "
                f"{c.work_limit:.3g} J): energy from nowhere at the patch's joint")

    def settle(self, duration: float = SETTLE) -> None:
        """Let the patch come to rest on the carpet (no bodies: MuJoCo is
        not stepped), the carpet under it integrated with the grains' load;
        the result is the pristine state."""
        c = self.carpet
        car = c.carpet
        dt = self.model.opt.timestep
        nsub = c.substeps
        for _ in range(max(1, int(round(duration / dt)))):
            self._grain_substeps(False)
            j0, j1, i0, i1 = (int(a) for a in c.awake[0])
            car.f_ext[:] = 0.0
            car.f_ext[2] = self.carpet_load
            for _s in range(nsub):
                car.substep_region(dt / nsub, j0, j1, i0, i1)
        car.f_ext[:] = 0.0
        ag = self.soil
        ag.f_ext[:] = 0.0
        ag._pristine = ag.snapshot()
        car._pristine = car.state.copy()
        c.reset()
        c.bias[:] = self.carpet_load
        self.grain_work = 0.0
        self._pristine = self.carpet_load.copy()
        self._pristine_hist = self._fhist.copy()

    def reset(self) -> None:
        """Pristine carpet and patch (as settled), counters at zero."""
        self.carpet.reset()
        self.grains.reset()
        self._fhist[:] = self._pristine_hist if self._pristine is not None else 0.0
        self.carpet._ipar[3] = 1
        if self._pristine is not None:
            self.carpet.bias[:] = self._pristine
            self.carpet_load[:] = self._pristine
        self.grain_work = 0.0
        self._unchecked = 0

    # -- queries -------------------------------------------------------------
    def height(self, x, y):
        """Top of the ground [m] at ``(x, y)`` [m]: the grains' top where
        they lie over the carpet, else the carpet's surface."""
        hc = np.asarray(self.carpet.height(x, y), float)
        hg = np.asarray(self.soil.height(x, y), float)
        return np.maximum(hc, hg)

    @property
    def timers(self):
        return self.carpet.timers

    @property
    def substeps_carpet(self) -> int:
        return self.carpet.substeps


def attach_hybrid(model, data, region, carpet_for, *, terrain=None, cell=None,
                  grain_preset=None, grain_radius=None, depth=None, seed: int = 0,
                  settle: float = SETTLE, dims=None, grain_top=None) -> HybridCoupling:
    """A carpet under ``(model, data)`` with an agglomerate patch in
    ``region`` (``mjsoil.attach(model, data, ..., grains=region)``).

    ``region``: the patch's box ``(xmin, xmax, ymin, ymax[, zmax])`` [m],
    inside the soil's extent; ``zmax`` its top (default: the terrain's
    highest surface in the box); ``depth`` [m] its thickness under the top
    (default :data:`DEPTH`; where the terrain lies lower the grains fill down
    to it: a bank's face in the box is grains; ``grain_top="terrain"``: the
    top follows the terrain's surface, a skin ``depth`` m deep, and ``zmax``
    must not be given); ``grain_preset`` (default
    :data:`PRESET`) and ``grain_radius`` [m] (default :data:`RADIUS`) the
    grains'. ``carpet_for(terrain)`` lays the carpet (a
    :class:`SoilCoupling`; :func:`mjsoil.attach` passes itself with the
    user's carpet settings), first on ``terrain`` to know its extent, then
    on the terrain lowered under the box (:func:`patch_terrain`); the patch
    settles ``settle`` s on it. 3D soils only."""
    from ._model import custom as _custom
    if dims not in (None, 3) or (dims is None and int(_custom(model, "mjsoil/dims") or 3) != 3):
        raise ValueError(f"dims = {dims!r} is invalid with grains=: the hybrid patch is 3D; "
                         f"valid: 3")
    terr = _terrain.get(terrain if terrain is not None
                        else (_custom(model, "mjsoil/terrain") or "flat"))
    cell = float(cell or _custom(model, "mjsoil/cell") or 0.02)
    depth = v.positive("depth", DEPTH if depth is None else depth, "m")
    gp = v.choice("grain_preset", PRESET if grain_preset is None else grain_preset,
                  _gpresets.names())
    rad = v.positive("grain_radius", RADIUS if grain_radius is None else grain_radius, "m")
    # the carpet as the user asked, to know its extent (the region is checked
    # against it before anything is lowered)
    probe = carpet_for(terr)
    ex = probe.carpet.model.extent
    del probe
    x0, x1, y0, y1, top = check_region(region, ex, cell)
    xs, ys = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
    if grain_top not in (None, "terrain"):
        raise ValueError(f"grain_top = {grain_top!r} is invalid: valid are None (a flat top, "
                         f"zmax) and 'terrain' (the top follows the terrain)")
    if grain_top == "terrain":
        if top is not None:
            raise ValueError(f"grains = {region!r} gives zmax = {top!r} with grain_top="
                             f"'terrain': give one or the other")
        top = terr.surface
    else:
        top = float(terr.surface(xs, ys).max()) if top is None else top
    if depth < 2 * rad:
        raise ValueError(f"depth = {depth!r} m is invalid: the patch must hold one grain of "
                         f"diameter {2 * rad:.4g} m; valid range is [{2 * rad:.4g}, inf)")
    lowered = patch_terrain(terr, (x0, x1, y0, y1), top, depth)
    carpet = carpet_for(lowered)
    kinds, fractions = _gpresets.get(gp, radius=rad)
    g = float(-model.opt.gravity[2])
    ag = patch_grains(kinds, fractions, (x0, x1, y0, y1), lowered.surface, top, g, seed=seed)
    h = grain_substep(model.opt.timestep, ag, max(kinds[0].stiffness, floor_stiffness(
        kinds[0].stiffness, carpet.carpet.model)))[1]
    grains = GrainCoupling(model, data, ag, geoms=list(carpet.geom_ids), step_dt=h)
    # the patch's solid fraction as laid: the grains' volume over the box's
    # volume between the floor and the top
    tz = top(xs, ys) if callable(top) else np.full(xs.shape, top)
    bulk = float(np.mean(np.maximum(tz - lowered.surface(xs, ys), 0.0))) * (x1 - x0) * (y1 - y0)
    phi = float((4.0 / 3.0 * math.pi * ag.rad ** 3).sum()) / bulk
    report = dict(carpet.report, kind="hybrid", grain_preset=gp, grain_radius=rad,
                  grains=ag.n, solid_fraction=phi, patch=dict(box=[x0, x1, y0, y1],
                                          top="terrain" if callable(top) else top, depth=depth))
    hyb = HybridCoupling(carpet, grains, report=report)
    hyb.settle(settle)
    return hyb
