"""MuJoCo bodies on an agglomerate, through the co-simulation contract of
DESIGN.md §3, and the grain bed behind ``mjsoil.attach(..., kind="grains")``.

Each physics step: ``mj_step1`` (poses and velocities) → one numba kernel,
:func:`geom_contacts`, the grains' contact forces against every coupled
primitive geom (sphere, capsule, ellipsoid, cylinder, box: the signed
distance of :func:`mjsoil.geometry.sdf_local`) at those poses, and their
exact opposite, force and torque about each body's centre of mass ``xipos``
→ *added* to the user's ``data.xfrc_applied`` → ``mj_step2`` → the grains
advance one physics step with their contact forces held. The user's
``xfrc_applied`` reads back unchanged after :meth:`GrainCoupling.step`.

The contact force on a grain is held through the grains' substeps of one
physics step, so the physics step itself must be stable for the contact
stiffness: a too long ``model.opt.timestep`` is a ``ValueError``.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import _validate as v
from .. import geometry as G
from .._numba import NO_REFCOUNT, njit
from ..grains import Agglomerate
from ..grains import presets as _gpresets
from ..soil.carpet import MEMORY_FRACTION, physical_memory
from ..soil.laws import threshold_collision
from ._model import PRIMITIVES, check_integrator, point_velocity
from ._model import custom as _custom, disable_floors, select_geoms as _select_geoms


#: bed settling time [s] before a grain bed is handed to the user
SETTLE = 0.3
#: default bed depth [m] and margin [m] around the geoms' footprint
DEPTH = 0.03
MARGIN = 0.05


def _check_gravity(gvec) -> float:
    """Gravity [m/s^2] along -z (the bed's floor is horizontal): its size."""
    gx, gy, gz = (float(a) for a in gvec)
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    if not (math.isfinite(g) and gz < 0.0 and math.hypot(gx, gy) <= 1e-9 * g):
        raise ValueError(f"model.opt.gravity = ({gx:.4g}, {gy:.4g}, {gz:.4g}) m/s^2 is invalid "
                         f"for a grain bed: it needs gravity along -z, (0, 0, -g) with g > 0")
    return g


@njit(**NO_REFCOUNT)
def geom_contacts(gtype, gsize, gbody, rootid, geom_xpos, geom_xmat, xipos, cvel,
                  subtree_com, pos, vel, rad, k, z, mu, gt, kt, hist, h, axes, f_ext, wrench,
                  gcount):
    """Contact of grains with rigid primitive geoms, for all geoms at once.

    Geom ``g`` (row of ``gtype`` (ng,) MuJoCo type codes, ``gsize`` (ng, 3)
    [m], ``geom_xpos`` (ng, 3) [m], ``geom_xmat`` (ng, 9)) belongs to body
    ``gbody[g]``, whose velocity comes from ``cvel`` (nbody, 6) [rad/s, m/s]
    about ``subtree_com[rootid[b]]`` [m] (after ``mj_step1``). A grain ``i``
    (``pos``, ``vel`` (n, dim) [m], [m/s], radius ``rad[i]`` [m]) at signed
    distance ``d`` < ``rad[i]`` from the surface, outward normal ``n``, is
    pushed by the thresholded visco-elastic collision
    ``f = max(0, k (rad_i - d) - z v_n)`` (``k`` [N/m], ``z`` [N s/m],
    ``v_n`` the grain's speed along ``n`` relative to the body's surface
    point ``c = p - d n``) and dragged against the relative sliding ``v_t``:
    with ``kt = 0`` by ``gt |v_t|`` [N] capped at ``mu f`` (no history, it
    creeps), with ``kt > 0`` [N/m] by the elasto-plastic tangential spring
    of the grain pairs (``hist`` (ng, n, 3) [m] the stretch of grain ``i``
    against geom ``g``, grown by ``v_t h`` over the step ``h`` [s], turned
    into the tangent plane, slipping at ``mu f``: real stiction). Grain coordinates map to world
    axes ``axes`` (``[0, 2]`` in 2D: the x–z plane through each geom's
    centre, the force's y part dropped on both sides so the pair stays
    exactly opposite; ``[0, 1, 2]`` in 3D). Adds the force on each grain to
    ``f_ext`` (n, dim) [N] and its exact opposite, acting at ``c``, as force
    and torque about ``xipos[b]``, to ``wrench[b]`` (nbody, 6) [N, N m];
    ``gcount[g]`` the grains touching geom ``g``. Returns the total.
    """
    n, dim = pos.shape
    rmax = 0.0
    for i in range(n):
        if rad[i] > rmax:
            rmax = rad[i]
    total = 0
    for g in range(gtype.shape[0]):
        t = gtype[g]
        b = gbody[g]
        r = rootid[b]
        gp = geom_xpos[g]
        R = geom_xmat[g]
        x0, x1, y0, y1, z0, z1 = G.aabb(t, gsize[g], gp, R)
        lo0, hi0 = x0 - rmax, x1 + rmax
        lo2, hi2 = z0 - rmax, z1 + rmax
        lo1, hi1 = y0 - rmax, y1 + rmax
        s0, s1, s2 = gsize[g, 0], gsize[g, 1], gsize[g, 2]
        cnt = 0
        for i in range(n):
            px = pos[i, 0]
            pz = pos[i, dim - 1]
            if px < lo0 or px > hi0 or pz < lo2 or pz > hi2:
                hist[g, i, 0] = hist[g, i, 1] = hist[g, i, 2] = 0.0
                continue
            if dim == 3:
                py = pos[i, 1]
                if py < lo1 or py > hi1:
                    hist[g, i, 0] = hist[g, i, 1] = hist[g, i, 2] = 0.0
                    continue
            else:
                py = gp[1]
            dx, dy, dz = px - gp[0], py - gp[1], pz - gp[2]
            lx = R[0] * dx + R[3] * dy + R[6] * dz
            ly = R[1] * dx + R[4] * dy + R[7] * dz
            lz = R[2] * dx + R[5] * dy + R[8] * dz
            d, mx, my, mz = G.sdf_local(t, s0, s1, s2, lx, ly, lz)
            if d >= rad[i]:
                hist[g, i, 0] = hist[g, i, 1] = hist[g, i, 2] = 0.0
                continue
            nx = R[0] * mx + R[1] * my + R[2] * mz
            ny = R[3] * mx + R[4] * my + R[5] * mz
            nz = R[6] * mx + R[7] * my + R[8] * mz
            # the body's surface point nearest the grain, and its velocity
            cx, cy, cz = px - d * nx, py - d * ny, pz - d * nz
            sx, sy, sz, _, _, _ = point_velocity(cvel, subtree_com, b, r, cx, cy, cz)
            ux = vel[i, 0]
            uz = vel[i, dim - 1]
            uy = vel[i, 1] if dim == 3 else sy
            rel0, rel1, rel2 = ux - sx, uy - sy, uz - sz
            ddot = rel0 * nx + rel1 * ny + rel2 * nz
            f = threshold_collision(k, z, rad[i], d, ddot)
            if f <= 0.0:
                hist[g, i, 0] = hist[g, i, 1] = hist[g, i, 2] = 0.0
                continue
            cnt += 1
            t0 = rel0 - ddot * nx
            t1 = rel1 - ddot * ny
            t2 = rel2 - ddot * nz
            if dim == 2:
                t1 = 0.0                  # grains move in the x-z plane only
            if kt > 0.0:
                xi = hist[g, i]
                xn = xi[0] * nx + xi[1] * ny + xi[2] * nz
                xi[0] += h * t0 - xn * nx
                xi[1] += h * t1 - xn * ny
                xi[2] += h * t2 - xn * nz
                if dim == 2:
                    xi[1] = 0.0
                o0 = kt * xi[0] + gt * t0
                o1 = kt * xi[1] + gt * t1
                o2 = kt * xi[2] + gt * t2
                on = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
                cap = mu * f
                if on > cap:              # slips: the spring follows the cap
                    sc = cap / on
                    o0, o1, o2 = o0 * sc, o1 * sc, o2 * sc
                    xi[0] = (o0 - gt * t0) / kt
                    xi[1] = (o1 - gt * t1) / kt
                    xi[2] = (o2 - gt * t2) / kt
            else:
                fo = 0.0
                vt = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
                if vt > 0.0 and gt > 0.0:
                    ft = gt * vt
                    if ft > mu * f:
                        ft = mu * f
                    fo = ft / vt
                o0, o1, o2 = fo * t0, fo * t1, fo * t2
            g0 = f * nx - o0              # force on the grain (world axes)
            g1 = f * ny - o1
            g2 = f * nz - o2
            if dim == 2:
                g1 = 0.0
                f_ext[i, 0] += g0
                f_ext[i, 1] += g2
            else:
                f_ext[i, 0] += g0
                f_ext[i, 1] += g1
                f_ext[i, 2] += g2
            # its opposite acts on the body at c: force, and torque about xipos
            ax = cx - xipos[b, 0]
            ay = cy - xipos[b, 1]
            az = cz - xipos[b, 2]
            wrench[b, 0] -= g0
            wrench[b, 1] -= g1
            wrench[b, 2] -= g2
            wrench[b, 3] -= ay * g2 - az * g1
            wrench[b, 4] -= az * g0 - ax * g2
            wrench[b, 5] -= ax * g1 - ay * g0
        gcount[g] = cnt
        total += cnt
    return total


def _geom_ids(model, geoms, group):
    """Coupled geom ids: every collidable primitive geom of a moving body
    (``geoms`` None), a name pattern (fnmatch), or a list of names / ids."""
    if geoms is None or isinstance(geoms, str):
        ids = _select_geoms(model, geoms, group)
        if not ids:
            raise ValueError(f"no geom of the model can touch the grains (geoms={geoms!r}, "
                             f"group={group!r}): the grains touch primitive geoms (sphere, "
                             f"capsule, ellipsoid, cylinder, box) of moving bodies")
        return ids
    ids = []
    for g in geoms:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) if isinstance(g, str) else int(g)
        if not 0 <= gid < model.ngeom:
            raise ValueError(f"geom {g!r} is not in the model (ngeom = {model.ngeom})")
        if int(model.geom_type[gid]) not in PRIMITIVES:
            raise ValueError(f"geom {g!r} is a {mujoco.mjtGeom(model.geom_type[gid]).name}: only "
                             f"primitive geoms (sphere, capsule, ellipsoid, cylinder, box) touch "
                             f"the grains")
        ids.append(gid)
    if not ids:
        raise ValueError("geoms is empty: no geom to couple")
    return ids


class GrainCoupling:
    """Primitive geoms of ``(model, data)`` in contact with ``agglomerate``.

    ``geoms``: names or ids, or a name pattern, ``group`` geom group(s)
    (default: every primitive geom of a moving body; :func:`attach_grains`
    passes only the collidable ones). Contact law
    (default: the agglomerate's first grain kind): normal thresholded
    collision of ``stiffness`` [N/m] and ``damping`` [N s/m] at the grain's
    radius from the geom's surface; tangential: ``tangential_stiffness``
    [N/m] (the stick-slip spring; default 0, none: the viscous law the ball
    test was measured with) and ``tangential_damping`` [N s/m], capped at
    ``friction`` x normal. In 2D the grains lie in the x–z
    plane through each geom's centre.

    After a step: :attr:`wrench` (nbody, 6) the soil's force and torque on
    each body [N, N m] (about ``xipos``), :attr:`contacts` the grains
    touching, :attr:`geom_contacts` (per coupled geom).
    """

    def __init__(self, model, data, agglomerate: Agglomerate, *, geoms=None, group=None,
                 stiffness: float | None = None, damping: float | None = None,
                 friction: float | None = None, tangential_damping: float | None = None,
                 tangential_stiffness: float | None = None, report: dict | None = None,
                 step_dt: float | None = None):
        if not isinstance(agglomerate, Agglomerate):
            raise ValueError(f"agglomerate must be an Agglomerate, got {type(agglomerate).__name__}")
        check_integrator(model)
        self.model, self.data, self.soil = model, data, agglomerate
        # by default every primitive geom of a moving body, collidable in MuJoCo or not (a
        # geom with contype = conaffinity = 0 may be meant to touch the grains only)
        self.geoms = np.array(_geom_ids(model, "*" if geoms is None else geoms, group), np.int64)
        kind = agglomerate.kinds[0]
        self.k = v.positive("stiffness", kind.stiffness if stiffness is None else stiffness, "N/m")
        self.z = v.nonnegative("damping", kind.damping if damping is None else damping, "N s/m")
        self.mu = v.nonnegative("friction", kind.friction if friction is None else friction)
        self.gt = v.nonnegative("tangential_damping", kind.tangential_damping
                                if tangential_damping is None else tangential_damping, "N s/m")
        self.kt = v.in_range("tangential_stiffness", 0.0 if tangential_stiffness is None
                             else tangential_stiffness, 0.0, self.k, "N/m")
        bound = agglomerate.stable_dt(extra_stiffness=self.k)
        # the contact force is held over step_dt [s]: a physics step, or the
        # substep of a caller that recomputes the contacts within it (hybrid)
        held = model.opt.timestep if step_dt is None else v.positive("step_dt", step_dt, "s")
        if held > bound:
            raise ValueError(f"model.opt.timestep = {model.opt.timestep:.4g} s exceeds the "
                             f"stability bound {bound:.4g} s of the grains with a contact of "
                             f"stiffness {self.k:.4g} N/m (the contact force is held through a "
                             f"physics step): use a timestep <= {bound:.4g} s")
        self.dt_bound = bound
        self._axes = np.array([0, 2] if agglomerate.dims == 2 else [0, 1, 2], np.int64)
        self._gtype = np.ascontiguousarray(model.geom_type[self.geoms], np.int64)
        self._gsize = np.ascontiguousarray(model.geom_size[self.geoms], np.float64)
        self._gbody = np.ascontiguousarray(model.geom_bodyid[self.geoms], np.int64)
        self._rootid = np.ascontiguousarray(model.body_rootid, np.int64)
        self._gpos = np.zeros((len(self.geoms), 3))
        self._gmat = np.zeros((len(self.geoms), 9))
        self.wrench = np.zeros((model.nbody, 6))
        #: tangential stretch [m] of each grain against each coupled geom
        self._hist = np.zeros((len(self.geoms), agglomerate.n, 3))
        self.geom_contacts = np.zeros(len(self.geoms), np.int64)
        self.contacts = 0
        self._bodies = np.unique(self._gbody)
        self.report = dict(report or {}, soil_geoms=len(self.geoms), dt_bound=bound)

    def contact_forces(self) -> None:
        """Grain forces into ``soil.f_ext`` and body wrenches into
        :attr:`wrench`, from the current poses and velocities (after
        ``mj_step1``): one kernel call for all geoms and grains."""
        d, s = self.data, self.soil
        s.f_ext[:] = 0.0
        self.wrench[:] = 0.0
        np.take(d.geom_xpos, self.geoms, axis=0, out=self._gpos)
        np.take(d.geom_xmat, self.geoms, axis=0, out=self._gmat)
        self.contacts = geom_contacts(
            self._gtype, self._gsize, self._gbody, self._rootid, self._gpos, self._gmat,
            d.xipos, d.cvel, d.subtree_com, s.pos, s.vel, s.rad, self.k, self.z, self.mu,
            self.gt, self.kt, self._hist, self.model.opt.timestep, self._axes, s.f_ext,
            self.wrench, self.geom_contacts)

    def step(self, n: int = 1) -> None:
        """``n`` physics steps of the model and the grains."""
        n = v.positive_int("n", n)
        m, d = self.model, self.data
        bodies = self._bodies
        user = d.xfrc_applied[bodies].copy()
        try:
            for _ in range(n):
                mujoco.mj_step1(m, d)
                self.contact_forces()
                d.xfrc_applied[bodies] = user + self.wrench[bodies]
                mujoco.mj_step2(m, d)
                d.xfrc_applied[bodies] = user
                self.soil.step(m.opt.timestep)
        finally:
            d.xfrc_applied[bodies] = user

    def height(self, x, y=None) -> np.ndarray:
        """Top surface of the bed [m] at ``x`` (2D) or ``(x, y)`` (3D) [m]."""
        return self.soil.height(x, y)

    def body_wrench(self, body) -> np.ndarray:
        """The grains' force and torque on ``body`` (name or id) over the
        last step [N, N m], about its ``xipos``."""
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body) \
            if isinstance(body, str) else int(body)
        if not 0 <= b < self.model.nbody:
            raise ValueError(f"body {body!r} is not in the model (nbody = {self.model.nbody})")
        return self.wrench[b].copy()

    def reset(self) -> None:
        """The bed back to its pristine (settled) state; the model is the user's."""
        self.soil.reset()
        self._hist[:] = 0.0
        self.wrench[:] = 0.0
        self.contacts = 0


def _bed_grains(dims: int, extent, depth: float, d: float) -> int:
    """Grains of :meth:`Agglomerate.bed`'s lattice (diameter ``d`` [m]), counted
    from the same rows and spacings without building it."""
    step = d * (math.sqrt(3) / 2 if dims == 2 else math.sqrt(2) / 2)
    rows = max(1, int((depth - d) / step) + 1)
    per = 1.0
    for a in range(dims - 1):
        per *= max(1, int((extent[2 * a + 1] - extent[2 * a] - d) / d) + 1)
    return int(rows * per)


def bed_bytes(n: int, dims: int) -> int:
    """Memory [bytes] of an :class:`Agglomerate` of ``n`` grains: its
    per-grain arrays (position, velocity, external force, scratch force,
    reference, radius, mass, inverse mass, kind, cell link, wall stretches),
    the neighbour list and its stretches (8 pairs per grain, twice at a
    rebuild) and the pristine snapshot."""
    per = 8 * (5 * dims + 5 + 2 * dims * dims) \
        + 8 * 8 * (2 + dims) * 2 \
        + 8 * (2 * dims + 2 * dims * dims + 8 * (2 + dims))
    return n * per


def attach_grains(model, data, *, kind="grains", preset=None, grain_radius=None, depth=None,
                  extent=None, dims=None, geoms=None, group=None, terrain=None,
                  contact_stiffness=None, seed: int = 0) -> GrainCoupling:
    """A bed of grains under a MuJoCo model, coupled to it
    (``mjsoil.attach(model, data, kind="grains", ...)``).

    ``preset``: a grain preset (:func:`mjsoil.grains.presets.names`, default
    ``"sand"``); ``grain_radius`` [m] (default the preset's, 2 mm);
    ``depth`` [m] of the bed (default 3 cm), whose floor is at ``z = -depth``
    and top near ``z = 0`` (settled :data:`SETTLE` s, so a little below;
    ``soil.height`` and ``soil.report["surface"]`` say where); ``extent``
    ``(xmin, xmax)`` in 2D, ``(xmin, xmax, ymin, ymax)`` in 3D [m], walled
    (default the coupled geoms' footprint plus :data:`MARGIN`); ``dims`` 3
    or 2 (grains in the x–z plane, a slab one grain thick); ``geoms``,
    ``group`` as :class:`GrainCoupling`; ``contact_stiffness`` [N/m] of the
    geom–grain contact (default the grains'). Floor planes and height fields
    of the world stop colliding (the bed is the ground; ``report`` says
    which). ``model.opt.timestep`` must be within the coupled bound
    (``ValueError`` otherwise: nothing of the user's is changed silently).
    """
    kind = v.choice("soil kind", kind, ("carpet", "grains"))
    if kind == "carpet":
        raise ValueError(f"grain_radius = {grain_radius!r}, depth = {depth!r}: these set a "
                         f"grain bed, for kind='grains' only (kind='carpet' is the carpet)")
    if terrain not in (None, "flat"):
        raise ValueError(f"terrain = {terrain!r} is for kind='carpet': a grain bed is flat "
                         f"(floor z = -depth)")
    check_integrator(model)
    g_down = _check_gravity(model.opt.gravity)
    preset = preset if preset is not None else (_custom(model, "mjsoil/preset") or "sand")
    kinds, fractions = (_gpresets.get(preset) if grain_radius is None
                        else _gpresets.get(preset, radius=grain_radius))
    dims = dims if dims is not None else int(_custom(model, "mjsoil/dims") or 3)
    dims = v.choice("dims", dims, (2, 3))
    depth = v.positive("depth", DEPTH if depth is None else depth, "m")
    d = 2.0 * max(k.radius for k in kinds)
    if depth < d:
        raise ValueError(f"depth = {depth!r} m is invalid: the bed must hold one grain of "
                         f"diameter {d:.4g} m; valid range is [{d:.4g}, inf)")
    ids = _geom_ids(model, geoms, group)
    mujoco.mj_forward(model, data)
    if extent is None:
        gx = data.geom_xpos[ids]
        rb = model.geom_rbound[ids][:, None]
        lo = (gx - rb).min(axis=0) - MARGIN
        hi = (gx + rb).max(axis=0) + MARGIN
        extent = (lo[0], hi[0]) if dims == 2 else (lo[0], hi[0], lo[1], hi[1])
    ext = v.finite_array("extent", extent)
    if ext.shape != (2 * (dims - 1),):
        raise ValueError(f"extent = {tuple(ext.tolist())} is invalid for dims = {dims}: give "
                         + ("(xmin, xmax)" if dims == 2 else "(xmin, xmax, ymin, ymax)") + " [m]")
    # the bed must fit in memory: counted before anything is allocated
    n = _bed_grains(dims, ext, depth, d)
    need = bed_bytes(n, dims)
    allowed = int(MEMORY_FRACTION * physical_memory())
    if need > allowed:
        gib = 2.0 ** 30
        scale = (allowed / need) ** (1.0 / dims)
        raise ValueError(
            f"a grain bed over extent = {tuple(ext.tolist())} m, depth = {depth:.4g} m with "
            f"grain_radius = {d / 2:.4g} m holds about {n:.4g} grains, {need / gib:.4g} GiB, more "
            f"than the {allowed / gib:.4g} GiB allowed ({MEMORY_FRACTION:g} of the physical "
            f"memory): raise grain_radius to >= {d / 2 / scale:.3g} m, or shrink extent and depth")
    ag = Agglomerate.bed(kinds, dims=dims, extent=tuple(ext), depth=depth, fractions=fractions,
                         seed=seed, floor=-depth, gravity=g_down)
    soil = GrainCoupling(model, data, ag, geoms=ids, stiffness=contact_stiffness)
    ag.settle(SETTLE, dt=min(1e-3, 50 * ag.dt_stable))
    disabled = disable_floors(model)
    top = ag.pos[:, -1] + ag.rad
    soil.report.update(kind="grains", preset=preset, grains=ag.n, dims=dims,
                       extent=tuple(ext.tolist()), depth=depth,
                       grain_radius=float(kinds[0].radius),
                       surface=float(np.percentile(top, 90)), floor_disabled=disabled)
    return soil
