"""Co-simulation of MuJoCo rigid bodies with the plastic carpet (DESIGN §3).

``soil = mjsoil.attach(model, data, preset="dry_sand")`` returns a
:class:`SoilCoupling` that owns the soil and advances model and soil
together. One physics step:

1. ``mj_step1``: kinematics and velocities at the current state;
2. the active domains: each contacting geom's bounding box, projected to
   grid index ranges (plus a margin), merged where they overlap; soil
   outside them sleeps (it is at rest, and stays so);
3. soil substeps (from the coupled stability bound): at each, the signed
   distance of every surface mass in a domain to the geoms gives the normal
   contact (visco-elastic, repulsive, per unit area, integrated implicitly
   by the carpet) and the tangential stick-slip law (an elasto-plastic
   tangential spring capped at ``μ f_n``: the paper's family, real stiction);
   the carpet advances once;
4. every force on a soil mass has its exact opposite summed into the body's
   wrench about its centre of mass, averaged over the substeps, written to
   ``data.xfrc_applied`` (overwritten each step);
5. ``mj_step2``.

The soil is advanced exactly once per physics step (history-dependent state
is never stepped inside a MuJoCo callback).
"""
from __future__ import annotations

import fnmatch
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from . import _validate as v
from . import geometry as G
from . import presets as _presets
from . import terrain as _terrain
from ._numba import njit
from .carpet import Carpet, SoilDivergenceError, SAFETY, carpet_region

PRIMITIVES = (G.SPHERE, G.CAPSULE, G.ELLIPSOID, G.CYLINDER, G.BOX)
#: contact stiffness per area, as a multiple of the soil's elastic k_vert
CONTACT_STIFFNESS_RATIO = 3.0
#: tangential contact stiffness per area [Pa/m] as a multiple of k_horiz
TANGENT_STIFFNESS_RATIO = 20.0


@njit
def _contact_prepare(rects, nrect, grect, gtype, gsize, gpos, gmat, gvel, gomg, x, y,
                     rest_top, ux, uy, uz, vx, vy, vz, area, kn, cn_visc, kt, ct_visc, mu, h,
                     dbest, ck, cc, cn, cpen, cvn, cgeom, st, ft, fc, fext, bias):
    """Contacts of the surface masses inside the active domains with the
    geoms: each geom is tested only on the masses of its own box, and the
    deepest geom wins a mass. Normal law: written into the carpet's
    implicit-contact arrays (``ck, cc, cn, cpen, cvn``). Tangential: an
    elasto-plastic spring ``st`` [m] per mass that follows the relative
    sliding, capped at ``mu`` times the normal force of the last substep;
    its force goes to ``ft`` and the carpet's ``fext``, plus ``bias`` (ny, nx),
    a vertical force from elsewhere (the refinement surface's reaction) [N]."""
    for r in range(nrect):
        for j in range(rects[r, 0], rects[r, 1]):
            for i in range(rects[r, 2], rects[r, 3]):
                dbest[j, i] = 0.0
                ck[j, i] = -1.0               # marks "no geom yet"
    for g in range(gtype.shape[0]):
        if grect[g, 1] <= grect[g, 0]:
            continue
        for j in range(grect[g, 0], grect[g, 1]):
            for i in range(grect[g, 2], grect[g, 3]):
                px = x[i] + ux[j, i]
                py = y[j] + uy[j, i]
                pz = rest_top[j, i] + uz[j, i]
                d, n0, n1, n2 = G.sdf_world(gtype[g], gsize[g], gpos[g], gmat[g], px, py, pz)
                if d < dbest[j, i]:
                    dbest[j, i] = d
                    ck[j, i] = g               # winner so far (decoded below)
                    cn[0, j, i] = n0; cn[1, j, i] = n1; cn[2, j, i] = n2
    for r in range(nrect):
        for j in range(rects[r, 0], rects[r, 1]):
            for i in range(rects[r, 2], rects[r, 3]):
                g = int(ck[j, i])
                if g < 0:
                    ck[j, i] = 0.0
                    cgeom[j, i] = -1
                    st[0, j, i] = 0.0; st[1, j, i] = 0.0; st[2, j, i] = 0.0
                    ft[0, j, i] = 0.0; ft[1, j, i] = 0.0; ft[2, j, i] = 0.0
                    fext[0, j, i] = 0.0; fext[1, j, i] = 0.0; fext[2, j, i] = bias[j, i]
                    continue
                b0 = cn[0, j, i]; b1 = cn[1, j, i]; b2 = cn[2, j, i]
                px = x[i] + ux[j, i]
                py = y[j] + uy[j, i]
                pz = rest_top[j, i] + uz[j, i]
                # velocity of the body's surface at the mass
                rx = px - gpos[g, 0]; ry = py - gpos[g, 1]; rz = pz - gpos[g, 2]
                wx, wy, wz = gomg[g, 0], gomg[g, 1], gomg[g, 2]
                sx = gvel[g, 0] + wy * rz - wz * ry
                sy = gvel[g, 1] + wz * rx - wx * rz
                sz = gvel[g, 2] + wx * ry - wy * rx
                ck[j, i] = kn * area
                cc[j, i] = cn_visc * area
                cpen[j, i] = -dbest[j, i]
                cvn[j, i] = sx * b0 + sy * b1 + sz * b2
                if cgeom[j, i] != g:
                    st[0, j, i] = 0.0; st[1, j, i] = 0.0; st[2, j, i] = 0.0
                    cgeom[j, i] = g
                    fn_prev = kn * area * cpen[j, i]
                else:
                    fn_prev = fc[j, i]
                # sliding of the mass on the body, in the tangent plane
                qx = vx[j, i] - sx; qy = vy[j, i] - sy; qz = vz[j, i] - sz
                qn = qx * b0 + qy * b1 + qz * b2
                qx -= qn * b0; qy -= qn * b1; qz -= qn * b2
                tx = st[0, j, i] + h * qx; ty = st[1, j, i] + h * qy; tz = st[2, j, i] + h * qz
                tn = tx * b0 + ty * b1 + tz * b2
                tx -= tn * b0; ty -= tn * b1; tz -= tn * b2
                fx = -(kt * tx + ct_visc * qx) * area
                fy = -(kt * ty + ct_visc * qy) * area
                fz = -(kt * tz + ct_visc * qz) * area
                fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
                fmax = mu * fn_prev
                if fmag > fmax:
                    # slip: the spring stays on its yield surface
                    sc = fmax / fmag
                    fx *= sc; fy *= sc; fz *= sc
                    tx = -fx / (kt * area); ty = -fy / (kt * area); tz = -fz / (kt * area)
                st[0, j, i] = tx; st[1, j, i] = ty; st[2, j, i] = tz
                ft[0, j, i] = fx; ft[1, j, i] = fy; ft[2, j, i] = fz
                fext[0, j, i] = fx; fext[1, j, i] = fy; fext[2, j, i] = fz + bias[j, i]


@njit
def _contact_reaction(rects, nrect, gbody, xipos, x, y, rest_top, ux, uy, uz,
                      cgeom, cn, fc, ft, wrench_body, wrench_geom, soil_force):
    """Sum, with opposite sign, every contact force applied to the soil into
    the wrench of its body about the body's centre of mass (and per geom
    about the same point); ``soil_force`` gets the plain sum on the soil."""
    for r in range(nrect):
        j0, j1, i0, i1 = rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3]
        for j in range(j0, j1):
            for i in range(i0, i1):
                g = cgeom[j, i]
                if g < 0:
                    continue
                f = fc[j, i]
                fx = f * cn[0, j, i] + ft[0, j, i]
                fy = f * cn[1, j, i] + ft[1, j, i]
                fz = f * cn[2, j, i] + ft[2, j, i]
                soil_force[0] += fx; soil_force[1] += fy; soil_force[2] += fz
                b = gbody[g]
                rx = x[i] + ux[j, i] - xipos[b, 0]
                ry = y[j] + uy[j, i] - xipos[b, 1]
                rz = rest_top[j, i] + uz[j, i] - xipos[b, 2]
                tx = -(ry * fz - rz * fy); ty = -(rz * fx - rx * fz); tz = -(rx * fy - ry * fx)
                wrench_body[b, 0] -= fx; wrench_body[b, 1] -= fy; wrench_body[b, 2] -= fz
                wrench_body[b, 3] += tx; wrench_body[b, 4] += ty; wrench_body[b, 5] += tz
                wrench_geom[g, 0] -= fx; wrench_geom[g, 1] -= fy; wrench_geom[g, 2] -= fz
                wrench_geom[g, 3] += tx; wrench_geom[g, 4] += ty; wrench_geom[g, 5] += tz


@njit
def _domains(gtype, gsize, gpos, gmat, gvel, reach_t, x0, y0, dx, dy, nx, ny, margin,
             zmax_soil, grect, rects):
    """Active domains. ``grect`` (G, 4): each geom's box (grown by how far it
    can move in ``reach_t`` seconds) in grid indices (rows j0:j1, columns
    i0:i1), clipped to the grid, empty for geoms whose box is above
    ``zmax_soil``. ``rects``: those boxes plus ``margin`` cells, merged where
    they overlap (the soil that is integrated). Returns their number."""
    n = 0
    for g in range(gtype.shape[0]):
        grect[g, 0] = 0; grect[g, 1] = 0; grect[g, 2] = 0; grect[g, 3] = 0
        xmin, xmax, ymin, ymax, zmin, zmax = G.aabb(gtype[g], gsize[g], gpos[g], gmat[g])
        grow = reach_t * (abs(gvel[g, 0]) + abs(gvel[g, 1]) + abs(gvel[g, 2]))
        if zmin - grow > zmax_soil:
            continue
        gi0 = int(math.floor((xmin - grow - x0) / dx))
        gi1 = int(math.ceil((xmax + grow - x0) / dx)) + 1
        gj0 = int(math.floor((ymin - grow - y0) / dy))
        gj1 = int(math.ceil((ymax + grow - y0) / dy)) + 1
        if gi1 <= 0 or gj1 <= 0 or gi0 >= nx or gj0 >= ny:
            continue
        grect[g, 0] = max(gj0, 0); grect[g, 1] = min(gj1, ny)
        grect[g, 2] = max(gi0, 0); grect[g, 3] = min(gi1, nx)
        i0 = max(gi0 - margin, 0); j0 = max(gj0 - margin, 0)
        i1 = min(gi1 + margin, nx); j1 = min(gj1 + margin, ny)
        rects[n, 0] = j0; rects[n, 1] = j1; rects[n, 2] = i0; rects[n, 3] = i1
        n += 1
    merged = True
    while merged:
        merged = False
        for a in range(n):
            for b in range(a + 1, n):
                if (rects[a, 0] < rects[b, 1] and rects[b, 0] < rects[a, 1]
                        and rects[a, 2] < rects[b, 3] and rects[b, 2] < rects[a, 3]):
                    rects[a, 0] = min(rects[a, 0], rects[b, 0]); rects[a, 1] = max(rects[a, 1], rects[b, 1])
                    rects[a, 2] = min(rects[a, 2], rects[b, 2]); rects[a, 3] = max(rects[a, 3], rects[b, 3])
                    rects[b, :] = rects[n - 1, :]
                    n -= 1
                    merged = True
                    break
            if merged:
                break
    return n


@njit
def _clear_stale(old, nold, new, nnew, ck, cgeom, st, ft, fext, bias):
    """Masses that left every active domain lose their contact state."""
    for r in range(nold):
        for j in range(old[r, 0], old[r, 1]):
            for i in range(old[r, 2], old[r, 3]):
                inside = False
                for q in range(nnew):
                    if new[q, 0] <= j < new[q, 1] and new[q, 2] <= i < new[q, 3]:
                        inside = True
                        break
                if not inside:
                    ck[j, i] = 0.0
                    cgeom[j, i] = -1
                    for a in range(3):
                        st[a, j, i] = 0.0; ft[a, j, i] = 0.0; fext[a, j, i] = 0.0
                    fext[2, j, i] = bias[j, i]


@njit
def _geom_state(gids, gbody, rootid, geom_xpos, geom_xmat, cvel, subtree_com,
                gpos, gmat, gvel, gomg):
    """Pose and velocity of each soil geom from MuJoCo's arrays after
    ``mj_step1``: ``cvel`` is the body's spatial velocity (angular, linear) at
    the centre of mass of its kinematic tree (``subtree_com[root]``)."""
    for k in range(gids.shape[0]):
        g = gids[k]; b = gbody[k]; r = rootid[b]
        for a in range(3):
            gpos[k, a] = geom_xpos[g, a]
        for a in range(9):
            gmat[k, a] = geom_xmat[g, a]
        wx, wy, wz = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        rx = gpos[k, 0] - subtree_com[r, 0]
        ry = gpos[k, 1] - subtree_com[r, 1]
        rz = gpos[k, 2] - subtree_com[r, 2]
        gomg[k, 0] = wx; gomg[k, 1] = wy; gomg[k, 2] = wz
        gvel[k, 0] = cvel[b, 3] + wy * rz - wz * ry
        gvel[k, 1] = cvel[b, 4] + wz * rx - wx * rz
        gvel[k, 2] = cvel[b, 5] + wx * ry - wy * rx


@njit
def _coupled_step(cs, x, y, rest_top, gids, gbody, rootid, geom_xpos, geom_xmat, cvel,
                  subtree_com, xipos, gtype, gsize, gpos, gpos0, gmat, gvel, gomg,
                  dt, substeps, area, kn, cn_visc, kt, ct_visc, mu, margin, zmax_soil, chain,
                  grect, rects, old, nold, dbest, cgeom, st, ft, bias,
                  wrench_body, wrench_geom, soil_force, world_force):
    """One physics step of the soil under the bodies (DESIGN §3), after
    ``mj_step1``: geom poses, active domains, then ``substeps`` times
    contacts -> carpet -> reactions. Wrenches are averaged over the
    substeps. Returns (number of domains, flat index of a diverged mass or -1)."""
    u = cs[7]; vel = cs[8]; fext = cs[17]
    cn = cs[18]; ck = cs[19]; cc = cs[20]; cpen = cs[21]; cvn = cs[22]; fc = cs[23]
    ux = u[0, -1]; uy = u[1, -1]; uz = u[2, -1]
    vx = vel[0, -1]; vy = vel[1, -1]; vz = vel[2, -1]
    _geom_state(gids, gbody, rootid, geom_xpos, geom_xmat, cvel, subtree_com,
                gpos0, gmat, gvel, gomg)
    ny = ux.shape[0]; nx = ux.shape[1]
    dy = y[1] - y[0] if ny > 1 else 1e30
    nrect = _domains(gtype, gsize, gpos0, gmat, gvel, dt, x[0], y[0], x[1] - x[0], dy,
                     nx, ny, margin, zmax_soil, grect, rects)
    if chain:
        for g in range(grect.shape[0]):
            if grect[g, 3] > grect[g, 2]:
                grect[g, 0] = 0; grect[g, 1] = 1
        for r in range(nrect):
            rects[r, 0] = 0; rects[r, 1] = 1
    _clear_stale(old, nold, rects, nrect, ck, cgeom, st, ft, fext, bias)
    wrench_body[:, :] = 0.0
    wrench_geom[:, :] = 0.0
    soil_force[:] = 0.0
    world_force[:] = 0.0
    h = dt / substeps
    bad = -1
    for k in range(substeps):
        # the bodies move on during the MuJoCo step: translate their geoms
        for g in range(gpos.shape[0]):
            for a in range(3):
                gpos[g, a] = gpos0[g, a] + gvel[g, a] * (k * h)
        _contact_prepare(rects, nrect, grect, gtype, gsize, gpos, gmat, gvel, gomg, x, y,
                         rest_top, ux, uy, uz, vx, vy, vz, area, kn, cn_visc, kt, ct_visc, mu, h,
                         dbest, ck, cc, cn, cpen, cvn, cgeom, st, ft, fc, fext, bias)
        for r in range(nrect):
            b = carpet_region(h, cs, rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3],
                              world_force)
            if b >= 0 and bad < 0:
                bad = b
        _contact_reaction(rects, nrect, gbody, xipos, x, y, rest_top, ux, uy, uz,
                          cgeom, cn, fc, ft, wrench_body, wrench_geom, soil_force)
        if bad >= 0:
            break
    inv = 1.0 / substeps
    wrench_body *= inv
    wrench_geom *= inv
    soil_force *= inv
    world_force *= inv
    return nrect, bad


def _custom(model, key):
    """A ``<custom>`` text or numeric field of the model, or None."""
    for i in range(model.ntext):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) == key:
            adr = model.text_adr[i]
            return bytes(model.text_data[adr:adr + model.text_size[i]]).split(b"\0")[0].decode()
    for i in range(model.nnumeric):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i) == key:
            adr = model.numeric_adr[i]
            vals = model.numeric_data[adr:adr + model.numeric_size[i]]
            return float(vals[0]) if len(vals) == 1 else tuple(float(a) for a in vals)
    return None


@dataclass
class Timers:
    """Wall time per phase [s], accumulated since the last reset. ``soil``
    covers the whole soil step (contacts and carpet run in one compiled
    call; ``bench/bench_rover.py`` splits them)."""
    mujoco: float = 0.0
    soil: float = 0.0
    refinement: float = 0.0
    steps: int = 0

    def reset(self):
        self.mujoco = self.soil = self.refinement = 0.0
        self.steps = 0

    def as_dict(self):
        total = self.mujoco + self.soil + self.refinement
        return dict(mujoco_s=self.mujoco, soil_s=self.soil, refinement_s=self.refinement,
                    steps=self.steps, share_mujoco=self.mujoco / total if total else 0.0,
                    share_soil=self.soil / total if total else 0.0,
                    share_refinement=self.refinement / total if total else 0.0)


class SoilCoupling:
    """The soil under a MuJoCo model, advanced with it. Made by :func:`attach`."""

    def __init__(self, model, data, carpet: Carpet, geom_ids, *, contact_stiffness=None,
                 margin_cells=4, report=None, refinement=None, refine_every=1):
        self.model = model
        self.data = data
        self.carpet = carpet
        p = carpet.model.params
        self.geom_ids = np.asarray(geom_ids, dtype=np.int64)
        self.geom_body = model.geom_bodyid[self.geom_ids].astype(np.int64)
        self.gtype = model.geom_type[self.geom_ids].astype(np.int64)
        self.gsize = np.ascontiguousarray(model.geom_size[self.geom_ids], dtype=np.float64)
        ng = len(self.geom_ids)
        self.gpos = np.zeros((ng, 3)); self.gmat = np.zeros((ng, 9))
        self.gvel = np.zeros((ng, 3)); self.gomg = np.zeros((ng, 3))
        self.kn = (CONTACT_STIFFNESS_RATIO * p.k_vert if contact_stiffness is None
                   else v.positive("contact_stiffness", contact_stiffness, "Pa/m"))
        self.cn_visc = 2.0 * math.sqrt(self.kn * p.areal_density)
        self.kt = TANGENT_STIFFNESS_RATIO * p.k_horiz
        self.ct_visc = 2.0 * 0.5 * math.sqrt(self.kt * p.areal_density)
        self.mu = p.contact_friction
        cm = carpet.model
        shp = (cm.ny, cm.nx)
        self.cgeom = np.full(shp, -1, dtype=np.int64)
        self.st = np.zeros((3,) + shp)
        self.ft = np.zeros((3,) + shp)
        self.rest_top = np.ascontiguousarray(cm.rest_z[-1])
        # geoms whose box is above this never touch the soil (heave allowance 5 cm)
        self.zmax_soil = float(cm.rest_z[-1].max()) + 0.05
        self.grect = np.zeros((ng, 4), dtype=np.int64)
        self.dbest = np.zeros(shp)
        self.margin = int(margin_cells)
        self.rects = np.zeros((ng + 1, 4), dtype=np.int64)
        self.nrect = 0
        self._old = np.zeros((ng + 1, 4), dtype=np.int64)
        self.wrench_body = np.zeros((model.nbody, 6))
        self.wrench_geom = np.zeros((ng, 6))
        self.soil_force = np.zeros(3)
        self.timers = Timers()
        self.report = report or {}
        # the soil's substeps inside one MuJoCo step: the tangential spring is
        # explicit and counts in the bound (the normal contact is implicit)
        dt = model.opt.timestep
        self.substeps = carpet.substeps_for(dt, extra_stiffness_per_area=
                                            self.kt * 0.0 + 0.0)
        bound_t = 2.0 * math.sqrt(p.areal_density / self.kt)
        self.substeps = max(self.substeps, int(math.ceil(dt / (SAFETY * bound_t))))
        self.h = dt / self.substeps
        self._cs = carpet.kernel_args()
        self._gpos0 = np.zeros((ng, 3))
        self._soil_bodies = np.unique(self.geom_body)
        self.bias = np.zeros(shp)
        self.refinement = refinement
        self._refine_wrench = np.zeros((ng, 6))
        # energy bookkeeping of the body-side coupling (see _check_bodies)
        self.soil_work = 0.0                       # net work of the soil on the bodies [J]
        self._v0 = self._w0 = None
        self._body_work = np.zeros(model.nbody)
        mass = float(model.body_subtreemass[0])
        self.work_limit = max(2.0, 0.02 * mass * p_gravity(model))
        self._warn_seen = np.array([data.warning[i].number for i in range(len(data.warning))])
        self.refine_every = int(refine_every)

    # -- stepping --------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance model and soil by ``n`` physics steps."""
        m, d = self.model, self.data
        for _ in range(int(n)):
            t0 = time.perf_counter()
            mujoco.mj_step1(m, d)
            t1 = time.perf_counter()
            self._soil_step()
            t2 = time.perf_counter()
            mujoco.mj_step2(m, d)
            t3 = time.perf_counter()
            self.timers.mujoco += (t1 - t0) + (t3 - t2)
            self.timers.steps += 1
            self._check_bodies()

    def _soil_step(self):
        t0 = time.perf_counter()
        v, w = self._body_twists()
        if self._v0 is not None:
            self._account_work(v, w)
        self._v0, self._w0 = v, w
        c = self.carpet
        cm = c.model
        d = self.data
        self._old[:self.nrect] = self.rects[:self.nrect]
        self.nrect, bad = _coupled_step(
            self._cs, cm.x, cm.y, self.rest_top, self.geom_ids, self.geom_body,
            self.model.body_rootid, d.geom_xpos, d.geom_xmat, d.cvel, d.subtree_com, d.xipos,
            self.gtype, self.gsize, self.gpos, self._gpos0, self.gmat, self.gvel, self.gomg,
            self.model.opt.timestep, self.substeps, cm.cell_area, self.kn, self.cn_visc,
            self.kt, self.ct_visc, self.mu, self.margin, self.zmax_soil, cm.dims == 2,
            self.grect, self.rects, self._old, self.nrect, self.dbest, self.cgeom, self.st,
            self.ft, self.bias, self.wrench_body, self.wrench_geom, self.soil_force,
            c.world_force)
        c.state.time += self.model.opt.timestep
        if bad >= 0:
            c._diverged(bad, self.h)
        t1 = time.perf_counter()
        self.timers.soil += t1 - t0
        if self.refinement is not None:
            if self.timers.steps % self.refine_every == 0:
                self._refine()
            else:
                self._add_refinement_pushes()
            self.timers.refinement += time.perf_counter() - t1
        d.xfrc_applied[self._soil_bodies] = self.wrench_body[self._soil_bodies]
        self._last_wrench = self.wrench_body[self._soil_bodies].copy()

    def _refine(self):
        """Advance the refinement surface (paper §6) between the carpet below
        and the geoms above; its pushes on the geoms join their bodies'
        wrenches, its reaction on the carpet acts from the next step on."""
        r = self.refinement
        f, tq = r.step(self.model.opt.timestep * self.refine_every,
                       geoms=(self.gtype, self.gsize, self._gpos0, self.gmat, self.gvel))
        xi = self.data.xipos[self.geom_body]
        self._refine_wrench = np.hstack([f, tq + np.cross(self._gpos0 - xi, f)])
        self.bias[:] = r.reaction_on_carpet
        self._add_refinement_pushes()

    def _add_refinement_pushes(self):
        # held between refinement updates, like the reaction on the carpet
        np.add.at(self.wrench_body, self.geom_body, self._refine_wrench)
        self.wrench_geom += self._refine_wrench

    def _check_bodies(self):
        """The soil is passive: over time it can only take energy from the
        bodies (its elastic store is tiny). Energy it gives back, or a
        MuJoCo state that went non-finite (MuJoCo then resets it and only
        counts a warning), means the explicit body-side coupling is unstable
        at this time step: say so instead of carrying on."""
        d = self.data
        dt = self.model.opt.timestep
        hint = (f"the soil forces reach the bodies explicitly, once per physics step: lower "
                f"model.opt.timestep (now {dt} s) or the contact stiffness "
                f"(contact_stiffness, now {self.kn:.3g} Pa/m)")
        for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQACC):
            if d.warning[w].number > self._warn_seen[int(w)]:
                self._warn_seen[int(w)] = d.warning[w].number
                raise SoilDivergenceError(
                    f"MuJoCo state diverged at t = {d.time:.4f} s ({w.name}, dof "
                    f"{d.warning[w].lastinfo}; MuJoCo reset its state); {hint}")
        if self.soil_work > self.work_limit:
            b = int(np.argmax(self._body_work))
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body {b}"
            raise SoilDivergenceError(
                f"the soil gave {self.soil_work:.3g} J to the bodies by t = {d.time:.3f} s "
                f"(most to {name!r}: {self._body_work[b]:.3g} J; a passive soil can only take "
                f"energy, limit {self.work_limit:.3g} J): the coupling is unstable; {hint}")

    def _body_twists(self):
        """(linear velocity at the centre of mass, angular velocity) of each soil body."""
        d = self.data
        b = self._soil_bodies
        root = self.model.body_rootid[b]
        omg = d.cvel[b, :3]
        return d.cvel[b, 3:] + np.cross(omg, d.xipos[b] - d.subtree_com[root]), omg

    def _account_work(self, v1, w1):
        """Work of the last step's soil wrenches on the bodies [J], once its
        end velocities are known (``cvel`` after the next ``mj_step1``): the
        wrench is constant over a step, so its work is the wrench times the
        mean of the velocities at the step's start and end."""
        b = self._soil_bodies
        v = 0.5 * (self._v0 + v1)
        omg = 0.5 * (self._w0 + w1)
        w = self._last_wrench
        p = (w[:, :3] * v).sum(axis=1) + (w[:, 3:] * omg).sum(axis=1)
        dw = p * self.model.opt.timestep
        self._body_work[b] += dw
        self.soil_work += float(dw.sum())

    # -- state -----------------------------------------------------------
    def reset(self) -> None:
        """Pristine soil, no contact memory (the MuJoCo state is the caller's)."""
        self.carpet.reset()
        self.cgeom[:] = -1
        self.st[:] = 0.0
        self.ft[:] = 0.0
        self.nrect = 0
        self.bias[:] = 0.0
        self.soil_work = 0.0
        self._v0 = self._w0 = None
        self._body_work[:] = 0.0
        self._warn_seen[:] = [self.data.warning[i].number for i in range(len(self.data.warning))]
        if self.refinement is not None:
            self.refinement.reset()
        self.data.xfrc_applied[:] = 0.0
        self.timers.reset()

    # -- queries ---------------------------------------------------------
    def geom_wrench(self, geom) -> np.ndarray:
        """Soil wrench on one geom [N, N m] (force, torque about its body's
        centre of mass), averaged over the last step."""
        return self.wrench_geom[self._geom_index(geom)].copy()

    def body_wrench(self, body) -> np.ndarray:
        b = body if isinstance(body, (int, np.integer)) else \
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return self.wrench_body[b].copy()

    def _geom_index(self, geom):
        gid = geom if isinstance(geom, (int, np.integer)) else \
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom)
        hits = np.nonzero(self.geom_ids == gid)[0]
        if len(hits) == 0:
            raise ValueError(f"geom {geom!r} does not touch the soil; soil geoms: "
                             f"{', '.join(self.geom_names())}")
        return int(hits[0])

    def geom_names(self):
        return [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom{g}"
                for g in self.geom_ids]

    def contact_mask(self, bodies) -> np.ndarray:
        """(ny, nx) bool: surface masses in contact with any geom of ``bodies``."""
        sel = np.isin(self.geom_body, np.atleast_1d(bodies))
        idx = np.nonzero(sel)[0]
        return np.isin(self.cgeom, idx)

    def _under(self, bodies):
        """Contacts are only ever inside the active domains: look there only.
        Yields (mask, sinkage, normal force) per domain."""
        idx = np.nonzero(np.isin(self.geom_body, np.atleast_1d(bodies)))[0]
        uz = self.carpet.state.u[2, -1]
        f = self.carpet.contact["f"]
        for r in range(self.nrect):
            j0, j1, i0, i1 = self.rects[r]
            mask = np.isin(self.cgeom[j0:j1, i0:i1], idx)
            if mask.any():
                yield mask, -uz[j0:j1, i0:i1][mask], f[j0:j1, i0:i1][mask]

    def contact_pressure(self, bodies) -> float:
        """Mean normal pressure [Pa] under ``bodies`` (0 if not in contact)."""
        n, total = 0, 0.0
        for mask, _, f in self._under(bodies):
            n += int(mask.sum()); total += float(f.sum())
        return total / (n * self.carpet.model.cell_area) if n else 0.0

    def sinkage_under(self, bodies) -> float:
        """Deepest soil sinkage [m] under the masses touched by ``bodies``
        (sinkage below the rest surface; single-layer carpets)."""
        best = 0.0
        for _, s, _ in self._under(bodies):
            best = max(best, float(s.max()))
        return best

    def height_map(self) -> np.ndarray:
        """The visible soil surface [m]: the refinement surface when it is on,
        (n, m) over :meth:`height_grid`; else the carpet's (ny, nx)."""
        if self.refinement is not None:
            return self.refinement.surface()
        return self.carpet.surface()

    def height_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Node coordinates (x (m,), y (n,)) [m] of :meth:`height_map`."""
        if self.refinement is not None:
            md = self.refinement.model
            return md.x, md.y
        return self.carpet.model.x, self.carpet.model.y

    def height(self, x, y=None):
        """Soil surface height [m] at (x, y) [m] (refinement surface if on)."""
        if self.refinement is not None:
            return self.refinement.height(x, y)
        return self.carpet.height(x, y)


def p_gravity(model) -> float:
    return float(-model.opt.gravity[2])


def _select_geoms(model, rule, group):
    ids = []
    for g in range(model.ngeom):
        if model.geom_type[g] not in PRIMITIVES:
            continue
        b = model.geom_bodyid[g]
        if b == 0 or model.body_weldid[b] == 0:
            continue                         # static: part of the world
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 and rule is None \
                and group is None:
            continue                         # visual only: touches nothing
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if rule is not None and not fnmatch.fnmatch(name, rule):
            continue
        if group is not None and model.geom_group[g] not in np.atleast_1d(group):
            continue
        ids.append(g)
    return ids


def attach(model, data, preset=None, terrain=None, *, cell=None, extent=None, dims=None,
           width=None, geoms=None, group=None, layers=1, contact_stiffness=None,
           margin_cells=4, dtype=np.float64, refinement=None) -> SoilCoupling:
    """Lay a soil under a MuJoCo model and couple them.

    Settings may come from the MJCF (``<custom>`` fields ``mjsoil/preset``,
    ``mjsoil/terrain``, ``mjsoil/cell``, ``mjsoil/extent``, ``mjsoil/dims``,
    ``mjsoil/geoms``, ``mjsoil/width``); explicit arguments override them.

    ``preset``: soil preset name or :class:`SoilParams` (default dry_sand);
    ``terrain``: a Terrain or name (default flat, surface z = 0); ``cell`` [m]
    (default 0.02); ``extent`` (xmin, xmax, ymin, ymax) [m] (default: the
    bodies' footprint plus 2 m around); ``dims`` 3 or 2 (2 for planar models
    whose bodies move in x–z); ``geoms``: a name pattern (fnmatch) of the
    geoms that touch the soil, ``group``: geom group(s); by default every
    collidable primitive geom of a moving body (visual-only geoms, with
    contype = conaffinity = 0, touch nothing). Floor planes and height fields of the
    world stop colliding (the soil is the ground); what was done is in
    ``soil.report``. ``refinement``: None (off), True, or a dict of
    :class:`mjsoil.refinement.RefinementSurface` arguments (``shape``,
    ``params``, ``mass``) plus ``rate`` [Hz], its sampling rate (default:
    every physics step; the paper ran it at 150 Hz): the paper's fine surface
    between carpet and geoms (§6), used for rendering and height queries.
    """
    if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ValueError("model.opt.integrator is RK4, which cannot be split into mj_step1/"
                         "mj_step2 around the soil forces: use implicitfast, implicit or Euler")
    gvec = np.asarray(model.opt.gravity, float)
    if abs(gvec[0]) > 1e-12 or abs(gvec[1]) > 1e-12 or gvec[2] >= 0:
        raise ValueError(f"model.opt.gravity = {tuple(gvec)} is invalid: the soil needs gravity "
                         f"along -z (0, 0, -g)")
    preset = preset if preset is not None else (_custom(model, "mjsoil/preset") or "dry_sand")
    params = _presets.get(preset)
    terrain = terrain if terrain is not None else (_custom(model, "mjsoil/terrain") or "flat")
    terrain = _terrain.get(terrain)
    cell = cell if cell is not None else (_custom(model, "mjsoil/cell") or 0.02)
    dims = dims if dims is not None else int(_custom(model, "mjsoil/dims") or 3)
    width = width if width is not None else (_custom(model, "mjsoil/width") or None)
    geoms = geoms if geoms is not None else _custom(model, "mjsoil/geoms")
    ids = _select_geoms(model, geoms, group)
    if not ids:
        raise ValueError(f"no geom of the model can touch the soil (rule geoms={geoms!r}, "
                         f"group={group!r}): the soil touches primitive geoms (sphere, capsule, "
                         f"cylinder, box, ellipsoid) of moving bodies")
    mujoco.mj_forward(model, data)
    gx = data.geom_xpos[ids]
    if extent is None:
        extent = _custom(model, "mjsoil/extent")
    if extent is None:
        lo = gx.min(axis=0) - 2.0
        hi = gx.max(axis=0) + 2.0
        extent = (lo[0], hi[0], lo[1], hi[1])
    extent = tuple(float(e) for e in extent)
    if dims == 2:
        if width is None:
            ymax = max(float(np.abs(gx[:, 1]).max() + model.geom_rbound[ids].max()), 0.05)
            width = 2 * ymax
        ext = extent[:2]
    else:
        ext = extent
    # the soil must lie under the geoms
    inside = ((gx[:, 0] >= extent[0]) & (gx[:, 0] <= extent[1]))
    if dims == 3:
        inside &= (gx[:, 1] >= extent[2]) & (gx[:, 1] <= extent[3])
    if not inside.any():
        raise ValueError(f"the soil extent {extent} does not lie under the model's soil geoms "
                         f"(their x range {gx[:, 0].min():.3f}..{gx[:, 0].max():.3f} m, "
                         f"y range {gx[:, 1].min():.3f}..{gx[:, 1].max():.3f} m)")
    carpet = Carpet(params, terrain, extent=ext, cell=cell, dims=dims,
                    width=width if width is not None else 0.5, layers=layers,
                    gravity=-gvec[2], dtype=dtype)
    # the soil is the ground: world planes and height fields stop colliding
    disabled = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 and int(model.geom_type[g]) in (
                int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD)):
            if model.geom_contype[g] or model.geom_conaffinity[g]:
                model.geom_contype[g] = 0
                model.geom_conaffinity[g] = 0
                disabled.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}")
    report = dict(preset=params.name, terrain=terrain.name, cell=cell, dims=dims,
                  extent=carpet.model.extent, grid=(carpet.model.ny, carpet.model.nx),
                  soil_geoms=len(ids), floor_disabled=disabled)
    refine = None
    if refinement:
        from .refinement import RefinementSurface
        kw = dict(refinement) if isinstance(refinement, dict) else {}
        rate = kw.pop("rate", None)
        every = 1
        if rate is not None:
            rate = v.positive("refinement rate", rate, "Hz")
            every = max(1, int(round(1.0 / (rate * model.opt.timestep))))
            if abs(every * model.opt.timestep * rate - 1.0) > 1e-6:
                raise ValueError(
                    f"refinement rate {rate} Hz is not a whole number of physics steps of "
                    f"{model.opt.timestep} s: set model.opt.timestep to 1/(k*rate), e.g. "
                    f"{1.0 / (every * rate):.6g} s")
        refine = RefinementSurface(carpet, **kw)
        report["refinement"] = dict(shape=refine.shape, rate_hz=1.0 / (every * model.opt.timestep),
                                    mass_kg=refine.model.mass)
    soil = SoilCoupling(model, data, carpet, ids, contact_stiffness=contact_stiffness,
                        margin_cells=margin_cells, report=report, refinement=refine,
                        refine_every=every if refinement else 1)
    report["substeps"] = soil.substeps
    return soil
