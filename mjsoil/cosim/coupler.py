"""Co-simulation of MuJoCo rigid bodies with the plastic carpet (DESIGN §3).

``soil = mjsoil.attach(model, data, preset="dry_sand")`` returns a
:class:`SoilCoupling` that owns the soil and advances model and soil
together. One physics step:

1. ``mj_step1``: kinematics and velocities at the current state;
2. the active domains: each contacting geom's bounding box, projected to
   grid index ranges (plus a margin that grows while the soil at its border
   still moves), merged where they overlap; soil outside them sleeps (it is
   at rest, and stays so);
3. soil substeps (from the coupled stability bound): at each, the signed
   distance of every surface mass in a domain to the geoms gives the normal
   contact (visco-elastic, repulsive, per unit area, integrated implicitly
   by the carpet) and the tangential stick-slip law (an elasto-plastic
   tangential spring capped at ``μ f_n``: the paper's family, real stiction);
   the carpet advances once; where a geom has pushed the soil away and
   reaches the rigid substratum, the substratum itself holds it
   (:func:`_substratum_contact`);
4. every force on a soil mass has its exact opposite summed into the body's
   wrench about its centre of mass, averaged over the substeps, and added to
   the user's own ``data.xfrc_applied`` (what it held as ``step()`` was
   called: a push, a viewer's perturbation);
5. ``mj_step2``; once the call's last step is done, ``xfrc_applied`` holds
   the user's value again (the soil's wrench is ``soil.wrench_body``).

The soil is advanced exactly once per physics step (history-dependent state
is never stepped inside a MuJoCo callback).
"""
from __future__ import annotations

import math
import time

import mujoco
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.core.imputils import impl_ret_borrowed
from numba.experimental import structref
from numba.extending import intrinsic

from .. import _validate as v
from .. import geometry as G
from ..soil import calibration as _calibration
from ..soil import presets as _presets
from ..soil import terrain as _terrain
from . import _mjc
from .._numba import NO_REFCOUNT, njit
from ..soil.carpet import Carpet, SoilDivergenceError, SAFETY, carpet_region
from ..soil import bulldozing as _bulldozing
from ..soil import tiles as _tiles
# the contact passes' arrays never overlap either: compiled like the carpet's
# kernel, without run-time overlap checks
from ._model import check_integrator, point_velocity  # noqa: F401 (re-exported)
from ._model import custom as _custom, disable_floors, select_geoms as _select_geoms
from ..soil._carpet_kernel import _PIPELINE

# The step's helpers are forceinline (LLVM inlines them into _soil_step): a
# call to a separate numba function costs an error check per call, more than
# the helper's own work here.

_U = np.uint64        # unsigned grid indices: no negative-index wrap-around checks

#: contact stiffness per area, as a multiple of the soil's elastic k_vert (the
#: presets' plastic law leaves room for its give: see soil.calibration)
CONTACT_STIFFNESS_RATIO = _calibration.CONTACT_STIFFNESS_RATIO
#: [Pa/m] the least stiffness per area of the substratum's own hold on the
#: geoms (_substratum_contact): dry sand's contact (1.0e8), which bodies of a
#: few hundred grams at 2 ms steps take explicitly
ROCK_STIFFNESS = 1.0e8
#: tangential contact stiffness per area [Pa/m] as a multiple of k_horiz
TANGENT_STIFFNESS_RATIO = 20.0
#: the contact's tangential cap is ``mu f_n + c_a A``: the adhesion ``c_a``
#: [Pa] is this multiple of the soil's cohesion (the soil stuck to a body's
#: surface shears in the soil, at Mohr–Coulomb's ``c + σ tan φ``). Without
#: it a driven wheel on dry sand lacks the traction to roll (it spins in
#: place) and a lightly loaded wheel's torque on cohesive soil is 41-68 %
#: low against Wong–Reece (snow). The cap does not shrink with the normal
#: force; that a light body barely touching stiff cohesive soil cannot gain
#: energy from it is the tangential law's bound on the body's response
#: (_contact_prepare: the force never more than stops the slip in a step).
CONTACT_ADHESION_RATIO = 1.0
#: cells of soil integrated around the masses in contact: (fewest, most).
#: Each side of a geom's active domain grows while the soil on it moves
#: faster than WAKE_SPEED and shrinks back once it is at rest (see
#: _domains). A fixed margin of 4 gives the slip, sinkage and distance of 8
#: within their seed-to-seed spread, 2 makes a large slipping wheel slip 12 %
#: less (its bow wave and the rebound behind it are cut off); the adaptive
#: margin 2..8 is measured in docs/benchmarks.md; 1..8 together with a
#: border speed of 2 cm/s makes a stalled spinning wheel dig 2.2x deeper
#: (see WAKE_SPEED)
MARGIN_CELLS = (2, 8)
#: [m/s] a mass slower than this counts as at rest at a domain's border.
#: 2 cm/s was measured 5-10 % cheaper per step on cars (bench/bench_domains.py)
#: with their distance and sinkage unchanged, but a slowly loaded small foot
#: on fine cells (a 1.5 cm sphere at 20 N on 2.5 mm cells, tests/test_feet.py)
#: then sank 38.4 mm against Bekker's 30.6: the soil around it moves at
#: mm/s to cm/s while the load comes on and was put to sleep too early, so
#: the border threshold stays at 5 mm/s
WAKE_SPEED = 0.005
#: [s] of simulated time between two checks of the soil's own energy balance
#: (its mechanical energy against the bodies' work on it): a runaway of the
#: soil grows over seconds, and a check costs ~1 ms per 54 000 masses (rover4's
#: default grid; ~3 % of its physics at one check per 2 s)
ENERGY_CHECK_PERIOD = 2.0
BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


@njit(forceinline=True, **_PIPELINE)
def _contact_prepare(grect, gtype, gsize, grb, gpos, gmat, gvel, gomg, x, y,
                     rest_top, ux, uy, uz, vx, vy, vz, area, kn, cn_visc, kt, ct_visc, mu, adh, h,
                     dbest, ck, cc, cn, cpen, cvn, cgeom, st, ft, fc, fext, bias, cbox, gmob, gbody,
                     bcnt, nrm, floor_top):
    """Contacts of the surface masses with the geoms, each geom tested only
    on the masses of its own footprint ``grect`` (and, inside it, only where
    the mass lies within the geom's bounding sphere); the deepest geom wins a
    mass. Normal law: written into the carpet's implicit-contact arrays
    (``ck, cc, cn, cpen, cvn``). Tangential: an elasto-plastic spring ``st``
    [m] per mass that follows the relative sliding, capped at ``mu`` times the
    normal force of the last substep plus the adhesion ``adh`` [N] (per
    mass on level ground; ``adh / n_z`` where the terrain's rest normal
    ``nrm`` (3, ny, nx) leans: see the cap); its force goes to ``ft`` and the
    carpet's ``fext``, plus ``bias`` (ny, nx), a vertical force from elsewhere
    (the refinement surface's reaction) [N].

    ``dbest`` marks progress: 0 = not yet tested, < 0 = penetration of the
    deepest geom so far, 1 = decided (footprints may overlap). ``cbox``
    (G, 4) receives each geom's contact bounding box (rows j0:j1, columns
    i0:i1; empty if it touches nothing).

    The body's side is implicit (backward Euler): ``gmob`` (G,) is
    ``A (dt c_t + dt^2 k_t) / M_eff`` per soil mass in contact (see
    :func:`tangent_mobility`), ``bcnt`` (nbody, 2) the masses each body
    touched at the last substep and so far at this one; the trial force is
    divided by ``D = max(1, gmob N)`` (derivation in the loop)."""
    ng = gtype.shape[0]
    on_tol = ON_FACE * math.sqrt(area)     # [m] a node this near a face plane is on it
    # the masses each body touches: last substep's count (or, at a first
    # touch, its footprint's cells: the most it can touch), this one's from 0
    for g in range(ng):
        bcnt[gbody[g], 0] = 0.0
    for g in range(ng):
        b = gbody[g]
        if bcnt[b, 1] > 0.0:
            bcnt[b, 0] = bcnt[b, 1]
        else:
            bcnt[b, 0] += max(grect[g, 1] - grect[g, 0], 0) * max(grect[g, 3] - grect[g, 2], 0)
    for g in range(ng):
        bcnt[gbody[g], 1] = 0.0
    for g in range(ng):
        cbox[g, 0] = 1 << 60; cbox[g, 1] = 0; cbox[g, 2] = 1 << 60; cbox[g, 3] = 0
        for j in range(_U(grect[g, 0]), _U(grect[g, 1])):
            for i in range(_U(grect[g, 2]), _U(grect[g, 3])):
                dbest[j, i] = 0.0
                ck[j, i] = -1.0               # marks "no geom yet"
    for g in range(ng):
        # the geom's pose as scalars (no array views in the cell loop)
        rb2 = grb[g] * grb[g]
        t = gtype[g]
        s0, s1, s2 = gsize[g, 0], gsize[g, 1], gsize[g, 2]
        cx, cy, cz = gpos[g, 0], gpos[g, 1], gpos[g, 2]
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = (gmat[g, 0], gmat[g, 1], gmat[g, 2], gmat[g, 3],
                                              gmat[g, 4], gmat[g, 5], gmat[g, 6], gmat[g, 7],
                                              gmat[g, 8])
        # [m] the most the geom's surface moves in the substep (see _pressed_face)
        sweep = h * (math.sqrt(gvel[g, 0] ** 2 + gvel[g, 1] ** 2 + gvel[g, 2] ** 2)
                     + math.sqrt(gomg[g, 0] ** 2 + gomg[g, 1] ** 2 + gomg[g, 2] ** 2) * grb[g])
        for j in range(_U(grect[g, 0]), _U(grect[g, 1])):
            for i in range(_U(grect[g, 2]), _U(grect[g, 3])):
                dx = x[i] + ux[j, i] - cx
                dy = y[j] + uy[j, i] - cy
                dz = rest_top[j, i] + uz[j, i] - cz
                if dx * dx + dy * dy + dz * dz > rb2:
                    continue                  # outside the bounding sphere: no contact
                lx = m0 * dx + m3 * dy + m6 * dz
                ly = m1 * dx + m4 * dy + m7 * dz
                lz = m2 * dx + m5 * dy + m8 * dz
                if t == G.BOX or t == G.CYLINDER:
                    lx, ly, lz = _snap(t, s0, s1, s2, lx, ly, lz, on_tol)
                if _surely_outside(t, s0, s1, s2, lx, ly, lz):
                    continue                  # d > 0: no contact
                # signed distance in the geom's frame, normal back to the world
                d, l0, l1, l2 = G.sdf_local(t, s0, s1, s2, lx, ly, lz)
                if d <= 0.0 and (t == G.BOX or t == G.CYLINDER):
                    slack = sweep if floor_top[j, i] >= 0.0 else 0.0    # bare rock
                    d, l0, l1, l2 = _pressed_face(t, s0, s1, s2, lx, ly, lz, d, l0, l1, l2,
                                                  m0, m1, m2, m3, m4, m5, m6, m7, m8, on_tol,
                                                  slack)
                if d < dbest[j, i]:
                    dbest[j, i] = d
                    ck[j, i] = g               # winner so far (decoded below)
                    cn[0, j, i] = m0 * l0 + m1 * l1 + m2 * l2
                    cn[1, j, i] = m3 * l0 + m4 * l1 + m5 * l2
                    cn[2, j, i] = m6 * l0 + m7 * l1 + m8 * l2
    # A body under a column's surface mass. A node stands for its column: the
    # soil from the substratum up to the surface mass at z_m. A body that
    # meets the column's vertical over [z_b, z_t] with z_b < z_m, while the
    # mass lies in no geom (the body is under it, not pressing it: z_m > z_t),
    # is inside the column's soil, which the test above, of the surface mass
    # alone, cannot see: a body pushed sideways under its neighbours' surface
    # would travel through the soil unresisted (and off its extent). With one
    # surface per column, the room a body takes from the surface masses is
    # the body and its shadow above it: {(x, y) in its vertical projection P,
    # z >= z_b(x, y)}. A mass in the shadow takes a contact with that
    # region's way out, the shorter of
    #   - down, c = -z, pen = z_m - z_b (the mass down, compacting its column;
    #     the body pushed up, out of the soil), and
    #   - sideways, c = u horizontal, pen = the distance to P's edge along u
    #     (the column pushed back out of the shadow, whose confinement in the
    #     carpet, Rankine's passive pressure, then resists the body's
    #     sideways motion under the soil).
    # Either is the penalty k A pen^2 / 2 of a fixed direction, conservative,
    # and the carpet's backward Euler on the penetration along c is exact for
    # it (neither z_b nor P moves with the mass); a column that enters the
    # shadow at P's edge starts at pen = 0 (only the vertical way, taken
    # alone, kicked it in at z_m - z_b: measured, a 5 cm foot 97 mm deep in
    # snow left its rim masses at 0.36 m/s). (The chord z_t - z_b, the length
    # of body in the soil, was tried too: it does not shrink as body and mass
    # part, a repulsion from nowhere, the thrown rock's rebound 2.5 -> 3.5
    # m/s.) The winner is coded ck = -2 - g; a geom's own (signed-distance)
    # contact keeps priority, and of two bodies under one mass the deeper
    # wins. A mass within the face tolerance of a geom (a node on a box's or
    # cylinder's side plane, which the half-open rule of _pressed_face gave
    # to no face) is on it, not above it. Nothing changes for a body resting
    # on the soil, whose columns' masses all lie below it or inside it.
    for g in range(ng):
        t = gtype[g]
        s0, s1, s2 = gsize[g, 0], gsize[g, 1], gsize[g, 2]
        cx, cy, cz = gpos[g, 0], gpos[g, 1], gpos[g, 2]
        rb = grb[g]
        rb2 = rb * rb
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = (gmat[g, 0], gmat[g, 1], gmat[g, 2], gmat[g, 3],
                                              gmat[g, 4], gmat[g, 5], gmat[g, 6], gmat[g, 7],
                                              gmat[g, 8])
        for j in range(_U(grect[g, 0]), _U(grect[g, 1])):
            for i in range(_U(grect[g, 2]), _U(grect[g, 3])):
                if ck[j, i] >= 0.0:
                    continue                  # inside a geom: its own contact
                dx = x[i] + ux[j, i] - cx
                dy = y[j] + uy[j, i] - cy
                dz = rest_top[j, i] + uz[j, i] - cz
                rho2 = dx * dx + dy * dy
                if dz <= -rb or rho2 > rb2 or (dz < 0.0 and rho2 + dz * dz >= rb2):
                    continue                  # below the body (its bounding sphere), or beside it
                lx = m0 * dx + m3 * dy + m6 * dz
                ly = m1 * dx + m4 * dy + m7 * dz
                lz = m2 * dx + m5 * dy + m8 * dz
                if ((t == G.CYLINDER or t == G.CAPSULE) and lx * m6 + ly * m7 <= 0.0
                        and lx * lx + ly * ly > s0 * s0 * _OUT):
                    # outside the infinite cylinder of radius s0 about the axis, and not
                    # above the axis (the up direction's part across it, (m6, m7), points
                    # away): the vertical line down from the mass only leaves that cylinder,
                    # which holds the body; the mass is not above the body (no chord needed)
                    continue
                zb = G.vertical_chord(t, s0, s1, s2, cx, cy, cz, m0, m1, m2, m3, m4, m5,
                                      m6, m7, m8, cx + dx, cy + dy)[0]
                zm = cz + dz
                if not (zm > zb):
                    continue                  # the mass under the body (or no body there)
                d = zm - zb
                if t == G.BOX or t == G.CYLINDER:
                    lx, ly, lz = _snap(t, s0, s1, s2, lx, ly, lz, on_tol)
                if G.sdf_local(t, s0, s1, s2, lx, ly, lz)[0] <= on_tol:
                    continue                  # on the geom's surface: not above it
                # the other way out: sideways, out of the body's shadow
                dh, ex, ey = _shadow_exit(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy)
                if dh < d:
                    d = dh; ez = 0.0
                else:
                    ex = 0.0; ey = 0.0; ez = -1.0
                if -d < dbest[j, i]:
                    dbest[j, i] = -d
                    ck[j, i] = -2.0 - g
                    cn[0, j, i] = ex; cn[1, j, i] = ey; cn[2, j, i] = ez
    for gg in range(ng):
        for j in range(_U(grect[gg, 0]), _U(grect[gg, 1])):
            for i in range(_U(grect[gg, 2]), _U(grect[gg, 3])):
                if dbest[j, i] > 0.0:
                    continue                  # decided under an overlapping footprint
                g = int(ck[j, i])
                if g < -1:
                    g = -2 - g                # a body under the column (see above)
                d = dbest[j, i]
                dbest[j, i] = 1.0
                if g < 0 and cgeom[j, i] < 0:
                    # still free (its tangential state was cleared on release)
                    ck[j, i] = 0.0
                    fext[2, j, i] = bias[j, i]
                    continue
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
                jj = np.int64(j); ii = np.int64(i)
                cbox[g, 0] = min(cbox[g, 0], jj); cbox[g, 1] = max(cbox[g, 1], jj + 1)
                cbox[g, 2] = min(cbox[g, 2], ii); cbox[g, 3] = max(cbox[g, 3], ii + 1)
                ck[j, i] = kn * area
                cc[j, i] = cn_visc * area
                cpen[j, i] = -d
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
                # The body's side. The body takes these forces over its whole
                # MuJoCo step dt, explicitly: a spring K and damper C (the N
                # masses it touches, K = N k_t A, C = N c_t A) on a body of
                # effective mass M at the contact (mobility 1/M) then
                # reverses the slip past dt (C + dt K) / M = 1 (the friction
                # pushes the body past sticking, every step: the energy gain
                # the fuzz found, a light spinning ball on stiff soil). The
                # trial force F = -(K (x0 + dt V0) + C V0) is divided by D =
                # max(1, dt (C + dt K) / M): the body's velocity after the
                # step, V1 = V0 + dt F / (M D), is then V0 (1 - dt (C + dt K)
                # / (M D)) - dt K x0 / (M D): from a slack spring (x0 = 0) it
                # is driven toward sticking, at most to a stop, never past it
                # (its power F V on the slip is <= 0 over the step), and the
                # spring's own energy comes back at a stiffness K / D <= M /
                # dt^2 the body resolves (omega dt <= 1). Below that bound
                # (heavy bodies, soft soil: D = 1) the law is the explicit
                # one, unchanged; above it the stick is softer (K / D: a held
                # body creeps ~ g dt^2 more, 40 um at 2 ms) and sliding
                # friction stays mu f_n + adhesion.
                dimp = gmob[g] * bcnt[gbody[g], 0]
                dimp = dimp if dimp > 1.0 else 1.0
                kd = kt * area / dimp
                fx = -(kt * tx + ct_visc * qx) * area / dimp
                fy = -(kt * ty + ct_visc * qy) * area / dimp
                fz = -(kt * tz + ct_visc * qz) * area / dimp
                fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
                # Adhesion acts on the soil's surface: a column of horizontal
                # section A carries the surface element A / n_z of the terrain
                # (n its rest normal), 1 / cos(theta) more on a slope of
                # theta. Per horizontal A a block's face on a 35 deg slope
                # held 0.82 c_a of its area (its 80 nodes: 0.032 m^2 of a
                # 0.04 m^2 face); on level ground n_z = 1 (the same bits).
                fmax = mu * fn_prev + adh / nrm[2, j, i]
                if fmag > fmax:
                    # slip: the spring (stiffness k_t A / D) stays on its yield
                    # surface; Coulomb's slip dissipates f . q = -fmax |q_slip|
                    sc = fmax / fmag
                    fx *= sc; fy *= sc; fz *= sc
                    tx = -fx / kd; ty = -fy / kd; tz = -fz / kd
                bcnt[gbody[g], 1] += 1.0
                st[0, j, i] = tx; st[1, j, i] = ty; st[2, j, i] = tz
                ft[0, j, i] = fx; ft[1, j, i] = fy; ft[2, j, i] = fz
                fext[0, j, i] = fx; fext[1, j, i] = fy; fext[2, j, i] = fz + bias[j, i]


@njit(inline="always")
def _support_xy(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, c, s):
    """The geom's support function along the horizontal world direction
    (c, s, 0) (the farthest its points reach along it from its centre [m]);
    ``m0..m5`` the first two rows of its rotation (world = R local)."""
    w0 = m0 * c + m3 * s; w1 = m1 * c + m4 * s; w2 = m2 * c + m5 * s
    if t == G.SPHERE:
        return s0
    if t == G.BOX:
        return abs(w0) * s0 + abs(w1) * s1 + abs(w2) * s2
    if t == G.CYLINDER:
        q = 1.0 - w2 * w2
        return s1 * abs(w2) + s0 * math.sqrt(q if q > 0.0 else 0.0)
    if t == G.CAPSULE:
        return s1 * abs(w2) + s0
    return math.sqrt((s0 * w0) ** 2 + (s1 * w1) ** 2 + (s2 * w2) ** 2)   # ellipsoid


#: horizontal directions sampled for the way out of a body's shadow (then refined)
SHADOW_DIRS = 64


@njit(inline="always")
def _exit_len(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy, a):
    """The length [m] of the way out of a geom's vertical projection along
    the horizontal direction at angle ``a`` [rad] for the point ``(dx, dy)``
    [m] from its centre: the support function there less the point's reach
    along it (:func:`_shadow_exit`)."""
    c = math.cos(a); s = math.sin(a)
    return _support_xy(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, c, s) - (dx * c + dy * s)


@njit(inline="always")
def _shadow_exit(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy):
    """The shortest horizontal way out of a convex geom's vertical projection
    for a point inside it at ``(dx, dy)`` [m] from the geom's centre: its
    length ``h(u) - d . u`` minimised over horizontal unit vectors ``u``
    (``h`` the support function: the projection is convex, and this is the
    distance to its boundary) and the direction ``u`` (c, s). A sphere's is
    exact (``R - rho``, radial); the others sample :data:`SHADOW_DIRS`
    directions and refine the best two by golden section (to ~1e-5 rad)."""
    if t == G.SPHERE:
        rho = math.sqrt(dx * dx + dy * dy)
        if rho > 0.0:
            return s0 - rho, dx / rho, dy / rho
        return s0, 1.0, 0.0
    # the best two samples (a box's projection is a polygon: the distance
    # along u has a kink at each edge's normal, and two edges' minima may lie
    # within a sample of each other), each refined by golden section
    b1 = math.inf; a1 = 0.0; b2 = math.inf; a2 = 0.0
    step = 2.0 * math.pi / SHADOW_DIRS
    for k in range(SHADOW_DIRS):
        a = k * step
        e = _exit_len(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy, a)
        if e < b1:
            b2 = b1; a2 = a1; b1 = e; a1 = a
        elif e < b2:
            b2 = e; a2 = a
    best = math.inf; ab = 0.0
    gr = 0.6180339887498949
    for r in range(2):
        ac = a1 if r == 0 else a2
        lo = ac - step; hi = ac + step
        for _ in range(24):
            p1 = hi - gr * (hi - lo); p2 = lo + gr * (hi - lo)
            e1 = _exit_len(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy, p1)
            e2 = _exit_len(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy, p2)
            if e1 < e2:
                hi = p2
            else:
                lo = p1
        a = 0.5 * (lo + hi)
        e = _exit_len(t, s0, s1, s2, m0, m1, m2, m3, m4, m5, dx, dy, a)
        if e < best:
            best = e; ab = a
    if b1 < best:
        best = b1; ab = a1
    return best, math.cos(ab), math.sin(ab)


_OUT = 1.0 + 1e-9     # a squared distance this far past the radius is surely outside


@njit(inline="always")
def _surely_outside(t, s0, s1, s2, px, py, pz):
    """A local point that is certainly outside the geom (signed distance
    > 0), tested without a square root or division; False where unsure."""
    if t == G.BOX:
        return abs(px) > s0 or abs(py) > s1 or abs(pz) > s2
    if t == G.CYLINDER:
        return abs(pz) > s1 or px * px + py * py > s0 * s0 * _OUT
    if t == G.SPHERE:
        return px * px + py * py + pz * pz > s0 * s0 * _OUT
    if t == G.CAPSULE:
        vz = pz - min(max(pz, -s1), s1)
        return px * px + py * py + vz * vz > s0 * s0 * _OUT
    return False


#: a node within this fraction of a cell of a box's or cylinder's face plane
#: lies on it (see _pressed_face; node positions are exact to ~1e-16 m, and
#: nothing pushes an edge node along the edge's normal before it is touched)
ON_FACE = 1e-6


@njit(inline="always")
def _snap(t, s0, s1, s2, px, py, pz, tol):
    """A local point within ``tol`` [m] outside a box's or cylinder's face
    plane moved onto it (by at most ``tol``): a node on the plane is on it
    whichever way its coordinates round (see :func:`_pressed_face`)."""
    if t == G.BOX:
        if s0 < abs(px) <= s0 + tol:
            px = s0 if px > 0.0 else -s0
        if s1 < abs(py) <= s1 + tol:
            py = s1 if py > 0.0 else -s1
        if s2 < abs(pz) <= s2 + tol:
            pz = s2 if pz > 0.0 else -s2
        return px, py, pz
    if s1 < abs(pz) <= s1 + tol:
        pz = s1 if pz > 0.0 else -s1
    r2 = px * px + py * py
    if s0 * s0 < r2 <= (s0 + tol) * (s0 + tol):
        f = s0 / math.sqrt(r2)
        px *= f; py *= f
    return px, py, pz


@njit(inline="always")
def _owns(nx, ny):
    """Whether a node on a face plane of outward world normal (nx, ny, .)
    belongs to the body: the half-open rule, the face looking to -x (or,
    square to x, to -y) takes its plane's nodes, the opposite one leaves
    them (see :func:`_pressed_face`)."""
    return nx < 0.0 or (nx == 0.0 and ny < 0.0)


@njit(inline="always")
def _pressed_face(t, s0, s1, s2, px, py, pz, d, l0, l1, l2, m0, m1, m2, m3, m4, m5, m6, m7,
                  m8, tol, slack):
    """The face that carries a soil node inside (or on) a box or cylinder:
    its depth [m] and local outward normal, ``(d, l0, l1, l2)``, from the
    nearest face's (:func:`geometry.sdf_local`, ``d <= 0``); ``m0..m8`` the
    geom's rotation (world = R local, row-major), ``tol`` [m] the distance
    within which a node is on a face's plane.

    A node stands for its cell's column of soil, and the body presses the
    soil down through its lowest face (the one whose outward normal points
    most downward: a box's bottom, a wheel's tread), which is also the
    nearest face everywhere but within the contact's penetration
    (sub-millimetre) of the others. A node *on* another face's plane (a
    straight edge along a node line, common at round coordinates) is that
    face's by a tie of the distance field, and was pushed sideways out of the
    body with no load: the footprint lost the line (a 0.1 m strip at 1 cm
    cells stood on 9 of its 10). Taken by the pressing face instead, the
    line's whole columns go down with the body (a rigid indenter moves a
    column, whatever its contact's area) and the footprint gains it (11 of
    10). The grid's midpoint rule is exact in the mean only with half-open
    intervals: of a face plane's nodes, the body keeps those of its faces
    that look to -x (or, square to x, to -y) and leaves those of the
    opposite faces, as a rasteriser's edge rule does. A strip or wheel on
    node lines then stands on its true number of lines, as if its edges lay
    midway (its footprint is the midway one moved by half a cell).

    ``slack`` [m]: the pressing face also wins over a nearer one whose
    depth is less than its own by under ``slack``. The caller gives a node
    of bare rock (it never moves) the distance the body's surface moves in
    the substep: a body resting on rock is sunk into it by its contact's
    penetration (tens of um), and its side faces swept every rock node they
    met by that sliver. Taken by a side face, a node the body slides over
    was struck once, at the contact's full rate (``kc (pen + h v) + c v``
    along the side's normal, the rock not giving way): a 20 kg box sliding
    on a 35 deg rock slope at 0.1-0.5 m/s met 9 nodes at 83 N for one step
    per row, 1.7 N of drag in the mean, 1.9 % of its friction (its
    acceleration 8 % short). A rock step taller than the body moves in a
    substep still meets the side face. 0 elsewhere (soil nodes: the same
    bits as before)."""
    if t == G.BOX:
        ax = s0 - abs(px); ay = s1 - abs(py); az = s2 - abs(pz)
        sx = 1.0 if px >= 0.0 else -1.0
        sy = 1.0 if py >= 0.0 else -1.0
        sz = 1.0 if pz >= 0.0 else -1.0
        # the world z of each face's outward normal (the face on the node's side)
        zx = sx * m6; zy = sy * m7; zz = sz * m8
        if zz <= zx and zz <= zy:
            ap, q0, q1, q2 = az, 0.0, 0.0, sz
            a1, a2 = ax, ay
            o1 = _owns(sx * m0, sx * m3); o2 = _owns(sy * m1, sy * m4)
        elif zy <= zx:
            ap, q0, q1, q2 = ay, 0.0, sy, 0.0
            a1, a2 = ax, az
            o1 = _owns(sx * m0, sx * m3); o2 = _owns(sz * m2, sz * m5)
        else:
            ap, q0, q1, q2 = ax, sx, 0.0, 0.0
            a1, a2 = ay, az
            o1 = _owns(sy * m1, sy * m4); o2 = _owns(sz * m2, sz * m5)
        if -d >= ap or ap <= tol:
            return d, l0, l1, l2              # the nearest face presses (or none does)
        if a1 + slack < ap and not (a1 <= tol and o1):
            return d, l0, l1, l2              # a nearer face the node is not on, or left
        if a2 + slack < ap and not (a2 <= tol and o2):
            return d, l0, l1, l2
        return -ap, q0, q1, q2
    # cylinder: the cap on the node's side and the side surface
    rho = math.sqrt(px * px + py * py)
    ux, uy = (px / rho, py / rho) if rho > 0.0 else (1.0, 0.0)
    sz = 1.0 if pz >= 0.0 else -1.0
    ac = s1 - abs(pz); ar = s0 - rho
    if sz * m8 <= ux * m6 + uy * m7:
        ap, q0, q1, q2, ao = ac, 0.0, 0.0, sz, ar
        oo = _owns(ux * m0 + uy * m1, ux * m3 + uy * m4)
    else:
        ap, q0, q1, q2, ao = ar, ux, uy, 0.0, ac
        oo = _owns(sz * m2, sz * m5)
    if -d >= ap or ap <= tol or ((ao > tol or not oo) and ao + slack < ap):
        return d, l0, l1, l2
    return -ap, q0, q1, q2


@njit(forceinline=True, **_PIPELINE)
def _contact_reaction(grect, cbox, gbody, xipos, x, y, rest_top, ux, uy, uz,
                      cgeom, cn, fc, ft, dbest, wrench_body, wrench_geom, soil_force):
    """Sum, with opposite sign, every contact force applied to the soil into
    the wrench of its body about the body's centre of mass (and per geom
    about the same point); ``soil_force`` gets the plain sum on the soil.
    Contacts lie inside the footprints; ``dbest`` (1 = not yet summed, set
    by :func:`_contact_prepare`) keeps overlapping footprints from counting
    a mass twice. Each footprint is visited only over the bounding box of
    its parts in the contact boxes ``cbox`` (G, 4) (no mass outside them is
    in contact): the same masses, summed in the same order."""
    for gg in range(grect.shape[0]):
        bj0 = 1 << 60; bj1 = 0; bi0 = 1 << 60; bi1 = 0
        for g in range(cbox.shape[0]):
            a0 = max(grect[gg, 0], cbox[g, 0]); a1 = min(grect[gg, 1], cbox[g, 1])
            b0 = max(grect[gg, 2], cbox[g, 2]); b1 = min(grect[gg, 3], cbox[g, 3])
            if a1 > a0 and b1 > b0:
                bj0 = min(bj0, a0); bj1 = max(bj1, a1)
                bi0 = min(bi0, b0); bi1 = max(bi1, b1)
        for j in range(_U(bj0), _U(bj1)):
            for i in range(_U(bi0), _U(bi1)):
                if dbest[j, i] != 1.0:
                    continue
                dbest[j, i] = 2.0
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


@njit(forceinline=True)
def _substratum_contact(grect, gtype, gsize, grb, gbody, gpos, gmat, gvel, gomg, xipos, x, y,
                        sub, sub_top, cgeom, uz, floor, area, kn, cn_visc, wrench_body,
                        wrench_geom, rock_force):
    """The rigid substratum holds the geoms where the soil above it has been
    pushed away. Each node of a geom's footprint has a point of rock, at the
    substratum's height ``sub`` [m] under it; where that point lies inside
    the geom, and the node's own mass is not the rock under this geom
    already (a mass resting on the substratum in contact with it carries
    the body, see the carpet's kernel), the point pushes the body out along
    the geom's normal with the soil contact's law, ``kn A pen + c A
    v_pen`` [N] (``kn`` [Pa/m], ``c`` [Pa s/m], ``A`` the cell's area; a
    penalty of the signed distance, so conservative but for the damping).
    Its reaction goes to the fixed world: no soil mass feels it
    (``rock_force`` (3,) is added the total on the bodies [N]).
    ``sub_top`` [m]: the highest substratum, for a cheap test per geom.
    The rock is at least :data:`ROCK_STIFFNESS` stiff: a soft soil's own
    contact (snow: 2.9e6 Pa/m) would not hold a falling body."""
    krock = kn if kn > ROCK_STIFFNESS else ROCK_STIFFNESS
    crock = cn_visc * math.sqrt(krock / kn)
    for g in range(gtype.shape[0]):
        if gpos[g, 2] - grb[g] >= sub_top:
            continue                      # far above the rock
        b = gbody[g]
        t = gtype[g]
        s0, s1, s2 = gsize[g, 0], gsize[g, 1], gsize[g, 2]
        cx, cy, cz = gpos[g, 0], gpos[g, 1], gpos[g, 2]
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = (gmat[g, 0], gmat[g, 1], gmat[g, 2], gmat[g, 3],
                                              gmat[g, 4], gmat[g, 5], gmat[g, 6], gmat[g, 7],
                                              gmat[g, 8])
        rb2 = grb[g] * grb[g]
        for j in range(_U(grect[g, 0]), _U(grect[g, 1])):
            for i in range(_U(grect[g, 2]), _U(grect[g, 3])):
                if cgeom[j, i] == g and uz[j, i] <= floor[j, i]:
                    continue              # the mass there is the rock under this geom
                px = x[i]; py = y[j]; pz = sub[j, i]
                dx = px - cx; dy = py - cy; dz = pz - cz
                if dx * dx + dy * dy + dz * dz > rb2:
                    continue
                lx = m0 * dx + m3 * dy + m6 * dz
                ly = m1 * dx + m4 * dy + m7 * dz
                lz = m2 * dx + m5 * dy + m8 * dz
                if _surely_outside(t, s0, s1, s2, lx, ly, lz):
                    continue
                d, l0, l1, l2 = G.sdf_local(t, s0, s1, s2, lx, ly, lz)
                if not (d < 0.0):
                    continue
                n0 = m0 * l0 + m1 * l1 + m2 * l2
                n1 = m3 * l0 + m4 * l1 + m5 * l2
                n2 = m6 * l0 + m7 * l1 + m8 * l2
                # the body's surface velocity at the point, along the normal
                wx, wy, wz = gomg[g, 0], gomg[g, 1], gomg[g, 2]
                vn = ((gvel[g, 0] + wy * dz - wz * dy) * n0 + (gvel[g, 1] + wz * dx - wx * dz) * n1
                      + (gvel[g, 2] + wx * dy - wy * dx) * n2)
                f = (krock * (-d) + crock * vn) * area
                if f <= 0.0:
                    continue
                fx = -f * n0; fy = -f * n1; fz = -f * n2     # on the body
                rx = px - xipos[b, 0]; ry = py - xipos[b, 1]; rz = pz - xipos[b, 2]
                tx = ry * fz - rz * fy; ty = rz * fx - rx * fz; tz = rx * fy - ry * fx
                wrench_body[b, 0] += fx; wrench_body[b, 1] += fy; wrench_body[b, 2] += fz
                wrench_body[b, 3] += tx; wrench_body[b, 4] += ty; wrench_body[b, 5] += tz
                wrench_geom[g, 0] += fx; wrench_geom[g, 1] += fy; wrench_geom[g, 2] += fz
                wrench_geom[g, 3] += tx; wrench_geom[g, 4] += ty; wrench_geom[g, 5] += tz
                rock_force[0] += fx; rock_force[1] += fy; rock_force[2] += fz


@njit
def _index_range(lo, hi, o, step, n):
    """Grid indices [a, b) of the nodes o + k step within [lo, hi] grown by
    a quarter cell (a mass stays within elastic reach, a few mm, of its node
    in the plane: plastic shear lets material flow past it), clipped to 0..n."""
    a = int(math.ceil((lo - o) / step - 0.25))
    b = int(math.floor((hi - o) / step + 0.25)) + 1
    return max(a, 0), min(b, n)


@njit(forceinline=True)
def _footprints(gtype, gsize, grb, gpos, gmat, gvel, reach_t, x0, y0, dx, dy, nx, ny,
                zmax_soil, rest_top, uz, grect):
    """``grect`` (G, 4): the grid cells (rows j0:j1, columns i0:i1) each geom
    can touch during the step: its bounding box, grown by how far it moves
    in ``reach_t`` seconds, cut to the part of its bounding sphere that
    reaches below the highest soil surface there; empty for a geom above
    the soil."""
    for g in range(gtype.shape[0]):
        grect[g, 0] = 0; grect[g, 1] = 0; grect[g, 2] = 0; grect[g, 3] = 0
        # the world bounding box (G.aabb, on scalars: no array views)
        t = gtype[g]
        s0, s1, s2 = gsize[g, 0], gsize[g, 1], gsize[g, 2]
        ex = G._extent(t, s0, s1, s2, gmat[g, 0], gmat[g, 1], gmat[g, 2])
        ey = G._extent(t, s0, s1, s2, gmat[g, 3], gmat[g, 4], gmat[g, 5])
        ez = G._extent(t, s0, s1, s2, gmat[g, 6], gmat[g, 7], gmat[g, 8])
        xmin, xmax = gpos[g, 0] - ex, gpos[g, 0] + ex
        ymin, ymax = gpos[g, 1] - ey, gpos[g, 1] + ey
        zmin, zmax = gpos[g, 2] - ez, gpos[g, 2] + ez
        grow = reach_t * (abs(gvel[g, 0]) + abs(gvel[g, 1]) + abs(gvel[g, 2]))
        if zmin - grow > zmax_soil:
            continue
        i0, i1 = _index_range(xmin - grow, xmax + grow, x0, dx, nx)
        j0, j1 = _index_range(ymin - grow, ymax + grow, y0, dy, ny)
        if i1 <= i0 or j1 <= j0:
            continue
        # the highest soil surface under the box: only what of the geom lies
        # below it (and the distance it may move) can touch the soil
        ztop = -1e300
        for j in range(j0, j1):
            for i in range(i0, i1):
                z = rest_top[j, i] + uz[j, i]
                ztop = z if z > ztop else ztop
        ztop += grow
        if zmin > ztop:
            continue
        hz = gpos[g, 2] - ztop
        if hz > 0.0:
            # the bounding sphere cut at z = ztop: a disc of radius rxy
            rxy = math.sqrt(max(grb[g] * grb[g] - hz * hz, 0.0))
            i0, i1 = _index_range(max(xmin, gpos[g, 0] - rxy) - grow,
                                  min(xmax, gpos[g, 0] + rxy) + grow, x0, dx, nx)
            j0, j1 = _index_range(max(ymin, gpos[g, 1] - rxy) - grow,
                                  min(ymax, gpos[g, 1] + rxy) + grow, y0, dy, ny)
            if i1 <= i0 or j1 <= j0:
                continue
        grect[g, 0] = j0; grect[g, 1] = j1; grect[g, 2] = i0; grect[g, 3] = i1


@njit(forceinline=True)
def _line_speed(vel, j0, j1, i0, i1):
    """The fastest mass (|vx| + |vy| + |vz| [m/s], any layer) of the grid
    cells rows j0:j1, columns i0:i1 (one row or one column of cells)."""
    best = 0.0
    for l in range(vel.shape[1]):
        for j in range(j0, j1):
            for i in range(i0, i1):
                sp = abs(vel[0, l, j, i]) + abs(vel[1, l, j, i]) + abs(vel[2, l, j, i])
                best = sp if sp > best else best
    return best


#: a side of a geom's active domain that has to grow again within this many
#: physics steps of shrinking keeps the larger margin (see _domains)
REGROW_STEPS = 25


@njit(forceinline=True)
def _side(gdom, g, k, m, fast, mmin, mmax):
    """Side ``k`` of geom ``g``'s domain: its margin after this step [cells]
    from last step's ``m`` and whether the soil on it moves (``fast``); keeps
    its floor and shrink age in ``gdom`` (see :func:`_domains`)."""
    if fast:
        if gdom[g, 12 + k] <= REGROW_STEPS:           # it shrank just before
            gdom[g, 4 + k] = max(gdom[g, 4 + k], m + 1)
        new = m + 1
    else:
        new = max(m - 1, gdom[g, 4 + k])
        if new < m:
            gdom[g, 12 + k] = 0
    gdom[g, 12 + k] = min(gdom[g, 12 + k] + 1, REGROW_STEPS + 1)
    return min(max(new, mmin), mmax)


@njit(forceinline=True)
def _domains(cbox, gdom, vel, mmin, mmax, wake, ny, nx, rects):
    """Active domains ``rects``: the masses in contact (each geom's contact
    box ``cbox``) plus a margin, merged where they overlap. Only they are
    integrated: the rest of the soil sleeps (a released mass keeps its
    deformation), and a domain's border is a free edge.

    A free edge is only right where the soil is at rest, so each side of a
    geom's domain follows the soil's motion: it grows by a cell while the
    masses on it move faster than ``wake`` [m/s] (the bow wave ahead of a
    slipping wheel, the rebound of the soil released behind it), else it
    shrinks back by a cell; always between ``mmin`` and ``mmax`` cells from
    the contact box (``mmin = mmax``: a fixed margin).

    Shrinking cuts the links across the new border: where the soil around a
    body is deformed and at rest, their elastic forces are released and set
    the border's masses moving, the side grows back, the soil settles,
    shrinks again... a limit cycle that keeps a parked load's soil
    jittering. So a side that must grow again within :data:`REGROW_STEPS`
    of shrinking keeps that margin as its floor for as long as the contact
    box stays where it is (a rolling wheel's box moves, and its floors go
    back to ``mmin``).

    ``gdom`` (G, 16) int64, kept from step to step: columns 0-3 the domain
    (rows j0:j1, columns i0:i1), 4-7 each side's floor margin [cells], 8-11
    the contact box it was set for, 12-15 steps since each side last shrank.
    Returns the number of domains."""
    n = 0
    for g in range(cbox.shape[0]):
        if cbox[g, 1] <= cbox[g, 0]:
            for a in range(16):
                gdom[g, a] = 0
            continue
        moved = False
        for a in range(4):
            moved = moved or gdom[g, 8 + a] != cbox[g, a]
        if moved:
            for a in range(4):
                gdom[g, 4 + a] = mmin
                gdom[g, 8 + a] = cbox[g, a]
                gdom[g, 12 + a] = REGROW_STEPS + 1
        j0 = cbox[g, 0] - mmin; j1 = cbox[g, 1] + mmin
        i0 = cbox[g, 2] - mmin; i1 = cbox[g, 3] + mmin
        if mmax > mmin and gdom[g, 1] > gdom[g, 0]:
            a0, a1, b0, b1 = gdom[g, 0], gdom[g, 1], gdom[g, 2], gdom[g, 3]
            # each side's margin [cells]: last step's, grown or shrunk by the
            # motion of the soil on it
            mj0 = _side(gdom, g, 0, cbox[g, 0] - a0, _line_speed(vel, a0, a0 + 1, b0, b1) > wake,
                        mmin, mmax)
            mj1 = _side(gdom, g, 1, a1 - cbox[g, 1], _line_speed(vel, a1 - 1, a1, b0, b1) > wake,
                        mmin, mmax)
            mi0 = _side(gdom, g, 2, cbox[g, 2] - b0, _line_speed(vel, a0, a1, b0, b0 + 1) > wake,
                        mmin, mmax)
            mi1 = _side(gdom, g, 3, b1 - cbox[g, 3], _line_speed(vel, a0, a1, b1 - 1, b1) > wake,
                        mmin, mmax)
            j0 = cbox[g, 0] - mj0; j1 = cbox[g, 1] + mj1
            i0 = cbox[g, 2] - mi0; i1 = cbox[g, 3] + mi1
        gdom[g, 0] = max(j0, 0); gdom[g, 1] = min(j1, ny)
        gdom[g, 2] = max(i0, 0); gdom[g, 3] = min(i1, nx)
        for a in range(4):
            rects[n, a] = gdom[g, a]
        n += 1
    return _merge_rects(rects, n)


@njit(forceinline=True)
def _merge_rects(rects, n):
    """Merge the overlapping ones of the ``n`` rectangles ``rects`` (rows
    j0:j1, columns i0:i1) into their bounding boxes, until none overlap
    (a mass is integrated once per substep); returns the new count."""
    merged = True
    while merged:
        merged = False
        for a in range(n):
            for b in range(a + 1, n):
                if (rects[a, 0] < rects[b, 1] and rects[b, 0] < rects[a, 1]
                        and rects[a, 2] < rects[b, 3] and rects[b, 2] < rects[a, 3]):
                    rects[a, 0] = min(rects[a, 0], rects[b, 0]); rects[a, 1] = max(rects[a, 1], rects[b, 1])
                    rects[a, 2] = min(rects[a, 2], rects[b, 2]); rects[a, 3] = max(rects[a, 3], rects[b, 3])
                    for c in range(4):
                        rects[b, c] = rects[n - 1, c]
                    n -= 1
                    merged = True
                    break
            if merged:
                break
    return n


@njit(forceinline=True)
def _add_awake(awake, rects, n):
    """The hook of soil kept awake whatever the geoms do (``awake`` (A, 4):
    rows j0:j1, columns i0:i1; an empty row adds nothing), e.g. the carpet
    under a grain patch (:mod:`mjsoil.cosim.hybrid`): appended to the ``n``
    active domains ``rects`` and merged with those it overlaps. Returns
    the new count."""
    for q in range(awake.shape[0]):
        if awake[q, 1] <= awake[q, 0] or awake[q, 3] <= awake[q, 2]:
            continue
        for c in range(4):
            rects[n, c] = awake[q, c]
        n += 1
        n = _merge_rects(rects, n)
    return n


@njit(forceinline=True)
def _clear_stale(old, new, ck, cgeom, st, ft, fext, bias):
    """Masses that left every footprint lose their contact state."""
    for r in range(old.shape[0]):
        if (new[r, 0] <= old[r, 0] and old[r, 1] <= new[r, 1] and new[r, 2] <= old[r, 2]
                and old[r, 3] <= new[r, 3]) or old[r, 1] <= old[r, 0] or old[r, 3] <= old[r, 2]:
            continue                          # still inside its own new footprint (or empty)
        for j in range(old[r, 0], old[r, 1]):
            for i in range(old[r, 2], old[r, 3]):
                inside = False
                for q in range(new.shape[0]):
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
def _deepest(grect, cgeom, uz, owner, out):
    """``out[k]``: the deepest sinkage ``-uz`` [m] of the masses in contact
    with geoms of group k (``owner[g]`` = k, or -1 for none); contacts lie
    inside the footprints ``grect``."""
    out[:] = 0.0
    for gg in range(grect.shape[0]):
        for j in range(_U(grect[gg, 0]), _U(grect[gg, 1])):
            for i in range(_U(grect[gg, 2]), _U(grect[gg, 3])):
                g = cgeom[j, i]
                if g >= 0 and owner[g] >= 0 and -uz[j, i] > out[owner[g]]:
                    out[owner[g]] = -uz[j, i]


@njit(forceinline=True)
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
        vx, vy, vz, wx, wy, wz = point_velocity(cvel, subtree_com, b, r,
                                                gpos[k, 0], gpos[k, 1], gpos[k, 2])
        gomg[k, 0] = wx; gomg[k, 1] = wy; gomg[k, 2] = wz
        gvel[k, 0] = vx; gvel[k, 1] = vy; gvel[k, 2] = vz


@njit
def _body_work(sb, rootid, cvel, xipos, subtree_com, twist, last_wrench, have, dt, body_work):
    """Work [J] of the last step's soil wrenches on the bodies ``sb``, once
    the step's end velocities are known (``cvel`` after ``mj_step1``): a
    wrench is constant over a step, so its work is the wrench times the mean
    of the twists at the step's start and end. ``twist`` (B, 6) keeps (linear
    velocity at the centre of mass, angular velocity) for the next step."""
    total = 0.0
    for k in range(sb.shape[0]):
        b = sb[k]; r = rootid[b]
        vx, vy, vz, wx, wy, wz = point_velocity(cvel, subtree_com, b, r,
                                                xipos[b, 0], xipos[b, 1], xipos[b, 2])
        if have:
            p = (last_wrench[k, 0] * (twist[k, 0] + vx) + last_wrench[k, 1] * (twist[k, 1] + vy)
                 + last_wrench[k, 2] * (twist[k, 2] + vz) + last_wrench[k, 3] * (twist[k, 3] + wx)
                 + last_wrench[k, 4] * (twist[k, 4] + wy) + last_wrench[k, 5] * (twist[k, 5] + wz))
            dw = 0.5 * p * dt
            body_work[b] += dw
            total += dw
        twist[k, 0] = vx; twist[k, 1] = vy; twist[k, 2] = vz
        twist[k, 3] = wx; twist[k, 4] = wy; twist[k, 5] = wz
    return total


# the step's accumulators (acc[A_*]) and scalar settings (par[P_*], ipar[I_*])
A_WORK, A_MUJOCO, A_CONTACT, A_CARPET, A_STEPS, A_MOTOR, A_REFINE = 0, 1, 2, 3, 4, 5, 6
N_ACC = 7
P_DT, P_AREA, P_KN, P_CN, P_KT, P_CT, P_MU, P_ZMAX, P_WLIM, P_WAKE, P_ADH, P_SUBTOP = range(12)
I_SUB, I_MARGIN, I_CHAIN, I_BIAS, I_NRECT, I_HAVE, I_MMAX, I_BULL = 0, 1, 2, 3, 4, 5, 6, 7
#: a tiled soil's window (1 = tiled), and the bounds its footprints and
#: domains must keep within (rows j0 >= I_WJ0, j1 <= I_WJ1, columns alike)
#: before the window shifts (see _near_window_edge)
I_TILED, I_WJ0, I_WJ1, I_WI0, I_WI1 = 8, 9, 10, 11, 12
#: the side [nodes] of the tiles whose marks the steps write (see _mark_tiles)
I_TILE = 13
N_IPAR = 14
#: why a run of steps stopped early (NEED_SHIFT: a tiled soil's window must
#: move before the next step)
OK, SOIL_DIVERGED, MUJOCO_BAD, SOIL_GAVE_ENERGY, NEED_SHIFT = 0, 1, 2, 3, 4


@njit(forceinline=True)
def _near_window_edge(grect, rects, ipar):
    """Whether a footprint ``grect`` or an active domain (the first
    ``ipar[I_NRECT]`` of ``rects``) reaches past the guard bounds of a tiled
    soil's window (``ipar[I_WJ0:I_WI1 + 1]``): the window must shift before
    the next step (a window edge that is the grid's own never asks)."""
    for g in range(grect.shape[0]):
        if grect[g, 1] > grect[g, 0] and grect[g, 3] > grect[g, 2]:
            if (grect[g, 0] < ipar[I_WJ0] or grect[g, 1] > ipar[I_WJ1]
                    or grect[g, 2] < ipar[I_WI0] or grect[g, 3] > ipar[I_WI1]):
                return True
    for r in range(ipar[I_NRECT]):
        if (rects[r, 0] < ipar[I_WJ0] or rects[r, 1] > ipar[I_WJ1]
                or rects[r, 2] < ipar[I_WI0] or rects[r, 3] > ipar[I_WI1]):
            return True
    return False


@njit(forceinline=True)
def _mark_boxes(boxes, n, t, marks):
    """``marks[a, b] = 1`` for the tiles of side ``t`` that the first ``n``
    non-empty ``boxes`` (rows j0:j1, columns i0:i1) reach."""
    nr, nc = marks.shape
    for g in range(n):
        if boxes[g, 1] > boxes[g, 0] and boxes[g, 3] > boxes[g, 2]:
            for a in range(max(boxes[g, 0] // t, 0), min((boxes[g, 1] - 1) // t + 1, nr)):
                for b in range(max(boxes[g, 2] // t, 0), min((boxes[g, 3] - 1) // t + 1, nc)):
                    marks[a, b] = 1


@njit(forceinline=True)
def _mark_tiles(grect, gold, rects, ipar, marks):
    """Marks the window's tiles a step may write (``marks[tile row, tile
    column] = 1``): its footprints ``grect`` and the last step's ``gold``
    (the contacts), its active domains (the first ``ipar[I_NRECT]`` of
    ``rects``: the carpet). A tile never marked holds pristine soil: a
    window shift neither scans nor moves it
    (:meth:`mjsoil.soil.tiles.TileStore.shift`)."""
    t = ipar[I_TILE]
    _mark_boxes(grect, grect.shape[0], t, marks)
    _mark_boxes(gold, gold.shape[0], t, marks)
    _mark_boxes(rects, ipar[I_NRECT], t, marks)


# _soil_step and _run allocate nothing: they only borrow arrays that the
# SoilCoupling holds for as long as it lives. Compiled without numba's
# reference counting (``NO_REFCOUNT``), they skip the ~130 atomic increments
# and decrements of their tuples' arrays per physics step that numba's
# pruning leaves in code of this shape (~1.5 us a step).
@njit(inline="always", **NO_REFCOUNT)
def _soil_step(cs, x, y, rest_top, geo, mjd, work, par, ipar, acc, clock, ts):
    """The soil's part of one physics step (DESIGN §3), after ``mj_step1``:
    geom poses, footprints and active domains, then ``substeps`` times
    contacts -> carpet -> reactions; wrenches averaged over the substeps and
    written to ``xfrc_applied`` (:func:`_run` adds the user's own). Returns
    the flat index of a diverged mass or -1."""
    gids, gbody, rootid, gtype, gsize, grb, gpos, gpos0, gmat, gvel, gomg, sb = geo
    geom_xpos, geom_xmat, cvel, subtree_com, xipos, xfrc = mjd[:6]
    (grect, gold, rects, dbest, cgeom, st, ft, bias, wrench_body, wrench_geom, soil_force,
     world_force) = work[:12]
    last_wrench = work[13]
    cbox = work[17]
    gdom = work[19]
    sub = work[20]
    rock_force = work[21]
    gmob = work[22]; bcnt = work[23]; gmat0 = work[24]
    floor_top = cs[6][-1]
    dt = par[P_DT]; area = par[P_AREA]; kn = par[P_KN]; cn_visc = par[P_CN]
    kt = par[P_KT]; ct_visc = par[P_CT]; mu = par[P_MU]; adh = par[P_ADH]
    substeps = ipar[I_SUB]
    u = cs[7]; vel = cs[8]; fext = cs[17]
    cn = cs[18]; ck = cs[19]; cc = cs[20]; cpen = cs[21]; cvn = cs[22]; fc = cs[23]
    ux = u[0, -1]; uy = u[1, -1]; uz = u[2, -1]
    vx = vel[0, -1]; vy = vel[1, -1]; vz = vel[2, -1]
    t0 = _mjc.now(clock, ts)
    _geom_state(gids, gbody, rootid, geom_xpos, geom_xmat, cvel, subtree_com,
                gpos0, gmat, gvel, gomg)
    ny = ux.shape[0]; nx = ux.shape[1]
    dy = y[1] - y[0] if ny > 1 else 1e30
    for g in range(grect.shape[0]):
        for a in range(4):
            gold[g, a] = grect[g, a]
    _footprints(gtype, gsize, grb, gpos0, gmat, gvel, dt, x[0], y[0], x[1] - x[0], dy,
                nx, ny, par[P_ZMAX], rest_top, uz, grect)
    if ipar[I_CHAIN]:
        for g in range(grect.shape[0]):
            if grect[g, 3] > grect[g, 2]:
                grect[g, 0] = 0; grect[g, 1] = 1
    _clear_stale(gold, grect, ck, cgeom, st, ft, fext, bias)
    # (explicit loops: numba's whole-array operations cost more than these
    # few elements)
    _scale(wrench_body, 0.0)
    _scale(wrench_geom, 0.0)
    for a in range(3):
        soil_force[a] = 0.0
        world_force[a] = 0.0
        rock_force[a] = 0.0
    h = dt / substeps
    bad = -1
    nrect = 0
    t_contact = 0.0
    t_carpet = 0.0
    t1 = _mjc.now(clock, ts)
    t_contact += t1 - t0
    for g in range(gmat.shape[0]):
        for a in range(9):
            gmat0[g, a] = gmat[g, a]
    for k in range(substeps):
        # the bodies move on during the MuJoCo step: translate and rotate
        # their geoms. Rotated only once per step, a spinning or tumbling
        # body's surface would jump into the soil by |w| dt r at each step's
        # start, and the implicit contact would throw the masses it finds
        # inside out at penetration / h (the soil's energy from nowhere the
        # fuzz found: a tumbling box's corner on stiff soil, masses at 40 m/s)
        for g in range(gpos.shape[0]):
            for a in range(3):
                gpos[g, a] = gpos0[g, a] + gvel[g, a] * (k * h)
            _rotate(gmat0, gomg, g, k * h, gmat)
        _contact_prepare(grect, gtype, gsize, grb, gpos, gmat, gvel, gomg, x, y,
                         rest_top, ux, uy, uz, vx, vy, vz, area, kn, cn_visc, kt, ct_visc, mu, adh,
                         h, dbest, ck, cc, cn, cpen, cvn, cgeom, st, ft, fc, fext, bias, cbox,
                         gmob, gbody, bcnt, cs[4], floor_top)
        nrect = _domains(cbox, gdom, vel, ipar[I_MARGIN], ipar[I_MMAX], par[P_WAKE], ny, nx,
                         rects)
        nrect = _add_awake(work[25], rects, nrect)
        if ipar[I_BIAS]:
            # the refinement surface's weight on the active masses out of contact
            for r in range(nrect):
                for j in range(rects[r, 0], rects[r, 1]):
                    for i in range(rects[r, 2], rects[r, 3]):
                        if cgeom[j, i] < 0:
                            fext[2, j, i] = bias[j, i]
        t2 = _mjc.now(clock, ts)
        for r in range(nrect):
            b = carpet_region(h, cs, rects[r, 0], rects[r, 1], rects[r, 2], rects[r, 3],
                              world_force)
            if b >= 0 and bad < 0:
                bad = b
        t3 = _mjc.now(clock, ts)
        _contact_reaction(grect, cbox, gbody, xipos, x, y, rest_top, ux, uy, uz,
                          cgeom, cn, fc, ft, dbest, wrench_body, wrench_geom, soil_force)
        _substratum_contact(grect, gtype, gsize, grb, gbody, gpos, gmat, gvel, gomg, xipos,
                            x, y, sub, par[P_SUBTOP], cgeom, uz, floor_top, area, kn, cn_visc,
                            wrench_body, wrench_geom, rock_force)
        t4 = _mjc.now(clock, ts)
        t_contact += (t2 - t1) + (t4 - t3)
        t_carpet += t3 - t2
        t1 = t4
        if bad >= 0:
            break
    ipar[I_NRECT] = nrect
    for g in range(gmat.shape[0]):
        for a in range(9):
            gmat[g, a] = gmat0[g, a]          # the step's start pose (refinement, queries)
    inv = 1.0 / substeps
    _scale(wrench_body, inv)
    _scale(wrench_geom, inv)
    for a in range(3):
        soil_force[a] *= inv
        rock_force[a] *= inv
        world_force[a] *= inv
    for k in range(sb.shape[0]):
        for a in range(6):
            xfrc[sb[k], a] = wrench_body[sb[k], a]
            last_wrench[k, a] = wrench_body[sb[k], a]
    acc[A_CONTACT] += t_contact
    acc[A_CARPET] += t_carpet
    return bad


@njit(forceinline=True)
def _rotate(mat0, omg, g, t, mat):
    """``mat[g]`` = the rotation by ``omg[g] t`` (Rodrigues) of ``mat0[g]``
    (row-major 3 x 3, world from local): the geom's orientation ``t``
    seconds into the step at its angular velocity ``omg`` [rad/s]."""
    wx = omg[g, 0]; wy = omg[g, 1]; wz = omg[g, 2]
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    th = w * t
    if th < 1e-12:
        for a in range(9):
            mat[g, a] = mat0[g, a]
        return
    kx = wx / w; ky = wy / w; kz = wz / w
    sn = math.sin(th); cs = 1.0 - math.cos(th)
    # Q = I + sin(th) K + (1 - cos(th)) K^2, K the cross-product matrix of k
    q00 = 1.0 - cs * (ky * ky + kz * kz); q01 = -sn * kz + cs * kx * ky
    q02 = sn * ky + cs * kx * kz
    q10 = sn * kz + cs * kx * ky; q11 = 1.0 - cs * (kx * kx + kz * kz)
    q12 = -sn * kx + cs * ky * kz
    q20 = -sn * ky + cs * kx * kz; q21 = sn * kx + cs * ky * kz
    q22 = 1.0 - cs * (kx * kx + ky * ky)
    for c in range(3):
        r0 = mat0[g, c]; r1 = mat0[g, 3 + c]; r2 = mat0[g, 6 + c]
        mat[g, c] = q00 * r0 + q01 * r1 + q02 * r2
        mat[g, 3 + c] = q10 * r0 + q11 * r1 + q12 * r2
        mat[g, 6 + c] = q20 * r0 + q21 * r1 + q22 * r2


@njit(forceinline=True)
def _scale(a, f):
    """``a`` (n, k) times ``f`` in place (0: cleared)."""
    for r in range(a.shape[0]):
        for c in range(a.shape[1]):
            a[r, c] = 0.0 if f == 0.0 else a[r, c] * f


@njit
def _bad_state(warn, warn_seen):
    """Index of a MuJoCo bad-state warning (qpos, qvel, qacc) counted since
    the last look, or -1. MuJoCo resets such a state and only counts."""
    for w in (BADQPOS, BADQVEL, BADQACC):
        if warn[w] > warn_seen[w]:
            warn_seen[w] = warn[w]
            return w
    return -1


# inlined (numba IR) into its only caller, _run_packed, as _soil_step is into
# it: each is compiled once, inside _run_packed, instead of once on its own and
# again in every caller's module (the main job's compile: 45 -> 28 s)
@njit(inline="always", **NO_REFCOUNT)
def _run(n, do_step1, do_step2, step1, step2, mptr, dptr, clock, ts,
         cs, x, y, rest_top, geo, mjd, work, par, ipar, acc, user, bull):
    """``n`` physics steps: ``mj_step1`` -> soil -> ``mj_step2`` each, all in
    compiled code (``do_step1``/``do_step2`` False: the caller runs that half
    in Python, for one step). Stops early at the first problem. Returns
    (status, steps done, detail): status OK; SOIL_DIVERGED (detail: flat
    index of the mass); MUJOCO_BAD (detail: the warning); SOIL_GAVE_ENERGY.
    ``step1``, ``step2``, ``clock``: addresses of ``mj_step1``, ``mj_step2``,
    ``clock_gettime`` (:mod:`mjsoil.cosim._mjc`); ``mptr``, ``dptr``: of the
    ``mjModel`` and ``mjData``.

    The soil bodies' ``xfrc_applied`` as the call starts is the user's own
    wrench, kept in ``user`` (S, 6): each step MuJoCo gets it plus the soil's
    (the soil's work and the passive-soil check count the soil's alone), and
    it is written back once ``mj_step2`` is done (``do_step2``; else by the
    caller, after its own ``mj_step2``) or the run stopped.

    ``bull``: the bulldozing kernel's state (:meth:`Bulldozing.args`), run
    on each active domain after the soil's step where ``ipar[I_BULL]``."""
    cvel = mjd[2]; subtree_com = mjd[3]; xipos = mjd[4]
    sb = geo[11]; rootid = geo[2]
    twist = work[12]; last_wrench = work[13]; body_work = work[14]
    xfrc = mjd[5]
    for q in range(sb.shape[0]):
        for a in range(6):
            user[q, a] = xfrc[sb[q], a]
    status, done, detail = OK, n, 0
    for k in range(n):
        t0 = _mjc.now(clock, ts)
        if do_step1:
            _mjc.call_model_data(step1, mptr, dptr)
        t1 = _mjc.now(clock, ts)
        acc[A_MUJOCO] += t1 - t0
        acc[A_WORK] += _body_work(sb, rootid, cvel, xipos, subtree_com, twist, last_wrench,
                                  ipar[I_HAVE] != 0, par[P_DT], body_work)
        ipar[I_HAVE] = 1
        if acc[A_WORK] > par[P_WLIM]:
            status, done, detail = SOIL_GAVE_ENERGY, k, 0
            break
        bad = _soil_step(cs, x, y, rest_top, geo, mjd, work, par, ipar, acc, clock, ts)
        if ipar[I_TILE] > 0:
            _mark_tiles(work[0], work[1], work[2], ipar, work[26])
        # (added here, not in _soil_step: its code, and so its bits, stay as they were)
        for q in range(sb.shape[0]):
            for a in range(6):
                xfrc[sb[q], a] += user[q, a]
        if bad >= 0:
            status, done, detail = SOIL_DIVERGED, k, bad
            break
        if ipar[I_BULL]:
            rects = work[2]
            for r in range(ipar[I_NRECT]):
                _bulldozing.bulldoze_region(cs, rest_top, rects[r, 0], rects[r, 1], rects[r, 2],
                                            rects[r, 3], work[0], work[4], bull)
            _bulldozing_push(bull[7], geo, mjd, work, par[P_DT])
        if do_step2:
            t2 = _mjc.now(clock, ts)
            _mjc.call_model_data(step2, mptr, dptr)
            acc[A_MUJOCO] += _mjc.now(clock, ts) - t2
            w = _after_step2(mjd, work, par, acc)
            if w >= 0:
                status, done, detail = MUJOCO_BAD, k + 1, w
                break
            if ipar[I_TILED] and _near_window_edge(work[0], work[2], ipar):
                status, done, detail = NEED_SHIFT, k + 1, 0
                break
    if do_step2 or status != OK:
        for q in range(sb.shape[0]):
            for a in range(6):
                xfrc[sb[q], a] = user[q, a]
    return status, done, detail


#: [m/s] below this speed a geom's bulldozing work is charged as if it moved
#: this fast (the force -P v / max(|v|, V)^2 stays bounded at rest)
BULLDOZING_SPEED = 0.01


@njit(forceinline=True)
def _bulldozing_push(gwork, geo, mjd, work, dt):
    """Each geom's work ``gwork`` [J] on the soil it displaced this step
    (:func:`mjsoil.soil.bulldozing.bulldoze_region`), as a force against its
    motion: ``F = -(W/dt) v / max(|v|, BULLDOZING_SPEED)^2``, at most the
    geom's contact force, added to the soil's wrench on its body (about the
    centre of mass) and to ``xfrc_applied``; ``gwork`` cleared."""
    gbody = geo[1]; gpos0 = geo[7]; gvel = geo[9]; sb = geo[11]
    xipos = mjd[4]; xfrc = mjd[5]
    wrench_body = work[8]; wrench_geom = work[9]; last_wrench = work[13]
    vmin2 = BULLDOZING_SPEED * BULLDOZING_SPEED
    for g in range(gwork.shape[0]):
        w = gwork[g]
        gwork[g] = 0.0
        if not (w > 0.0):
            continue
        vx = gvel[g, 0]; vy = gvel[g, 1]; vz = gvel[g, 2]
        v2 = vx * vx + vy * vy + vz * vz
        sc = -w / (dt * (v2 if v2 > vmin2 else vmin2))
        fx = sc * vx; fy = sc * vy; fz = sc * vz
        fm = math.sqrt(fx * fx + fy * fy + fz * fz)
        fcap = math.sqrt(wrench_geom[g, 0] ** 2 + wrench_geom[g, 1] ** 2 + wrench_geom[g, 2] ** 2)
        if fm > fcap:
            k = fcap / fm
            fx *= k; fy *= k; fz *= k
        b = gbody[g]
        rx = gpos0[g, 0] - xipos[b, 0]; ry = gpos0[g, 1] - xipos[b, 1]
        rz = gpos0[g, 2] - xipos[b, 2]
        f6 = (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        for a in range(6):
            wrench_geom[g, a] += f6[a]
            wrench_body[b, a] += f6[a]
            xfrc[b, a] += f6[a]
        for q in range(sb.shape[0]):
            if sb[q] == b:
                for a in range(6):
                    last_wrench[q, a] += f6[a]


@njit
def _after_step2(mjd, work, par, acc):
    """Bookkeeping once ``mj_step2`` is done: the step count, the motors'
    positive work [J] (sum over actuators of max(force * velocity, 0) dt),
    each actuator's positive and signed work, the running sum of the
    per-geom soil wrenches; returns a MuJoCo
    bad-state warning counted during the step, or -1."""
    warn = mjd[6]; af = mjd[7]; av = mjd[8]
    wrench_geom = work[9]; warn_seen = work[15]; wsum = work[16]; act_work = work[18]
    acc[A_STEPS] += 1.0
    for a in range(af.shape[0]):
        w = af[a] * av[a] * par[P_DT]
        act_work[1, a] += w
        if w > 0.0:
            acc[A_MOTOR] += w
            act_work[0, a] += w
    for g in range(wsum.shape[0]):
        for a in range(6):
            wsum[g, a] += wrench_geom[g, a]
    return _bad_state(warn, warn_seen)


# One Python object carries everything _run reads and writes. A call hands
# numba one object instead of ~75 arrays: unboxing an array costs ~45 ns, so
# a call with them all cost ~3.4 us, about as much as MuJoCo's own step of a
# small car (bench/bench_call_overhead.py).
_RUN_FIELDS = ("step1", "step2", "mptr", "dptr", "clock", "ts", "cs", "x", "y", "rest_top",
               "geo", "mjd", "work", "par", "ipar", "acc", "user", "bull")


@structref.register
class _RunArgsType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class _RunArgs(structref.StructRefProxy):
    """The arguments of :func:`_run` after ``(n, do_step1, do_step2)``, fields
    named as there (references to the arrays, not copies)."""


structref.define_proxy(_RunArgs, _RunArgsType, list(_RUN_FIELDS))


@njit
def _pack(step1, step2, mptr, dptr, clock, ts, cs, x, y, rest_top, geo, mjd, work, par, ipar,
          acc, user, bull):
    return _RunArgs(step1, step2, mptr, dptr, clock, ts, cs, x, y, rest_top, geo, mjd, work,
                    par, ipar, acc, user, bull)


#: numba's MemInfo {refct, dtor, dtor_info, data, size}: the struct's payload
#: is at ``data`` (what numba's own ``NRT_MemInfo_data_fast`` reads)
_MEMINFO = ir.LiteralStructType([cgutils.intp_t, cgutils.voidptr_t, cgutils.voidptr_t,
                                 cgutils.voidptr_t, cgutils.intp_t])


@intrinsic
def _fields(typingctx, a):
    """The fields of a :class:`_RunArgs` as one tuple, borrowed: in a function
    compiled without reference counts (``NO_REFCOUNT``), where numba's own
    attribute access is refused, and where unpacking them with counts would
    cost two atomic operations per array (~1.5 us a call); the ``_RunArgs``
    keeps its arrays alive."""
    if not isinstance(a, _RunArgsType):
        return None
    names = list(a.field_dict)
    sig = types.Tuple([a.field_dict[name] for name in names])(a)

    def codegen(context, builder, signature, args):
        meminfo = cgutils.create_struct_proxy(a)(context, builder, value=args[0]).meminfo
        data = builder.load(cgutils.gep(builder, builder.bitcast(meminfo, _MEMINFO.as_pointer()),
                                        0, 3))
        payload = a.get_data_type()
        ptr = builder.bitcast(data, context.data_model_manager[payload].get_value_type()
                              .as_pointer())
        fields = cgutils.create_struct_proxy(payload)(context, builder, ref=ptr)
        out = context.make_tuple(builder, signature.return_type,
                                 [getattr(fields, name) for name in names])
        return impl_ret_borrowed(context, builder, signature.return_type, out)
    return sig, codegen


@njit(**NO_REFCOUNT)               # (no reference counts: see _soil_step)
def _run_packed(n, do_step1, do_step2, a):
    """:func:`_run` with its arguments packed by :func:`_pack`."""
    (step1, step2, mptr, dptr, clock, ts, cs, x, y, rest_top, geo, mjd, work, par, ipar, acc,
     user, bull) = _fields(a)
    return _run(n, do_step1, do_step2, step1, step2, mptr, dptr, clock, ts, cs, x, y, rest_top,
                geo, mjd, work, par, ipar, acc, user, bull)


def _shift_energy_cache(cache, marks, dtj, dti):
    """The tiles' energies [J] (:meth:`SoilCoupling._soil_energy`) after the
    window moved by ``dtj`` tile rows, ``dti`` tile columns (``marks``
    already moved): moved with it, 0 where tiles entered (their marks, where
    loaded, say they are new); a tile whose sum reaches (its links at
    ``i + 1``, ``j + 1``) into a tile that entered or past the window's new
    edge is marked to be summed again."""
    nr, nc = cache.shape
    old = cache.copy()
    cache[...] = 0.0
    keep = abs(dtj) < nr and abs(dti) < nc
    entered = np.ones((nr, nc), np.bool_)
    if keep:
        rs = slice(max(-dtj, 0), nr + min(-dtj, 0))
        cs = slice(max(-dti, 0), nc + min(-dti, 0))
        cache[rs, cs] = old[max(dtj, 0):nr + min(dtj, 0), max(dti, 0):nc + min(dti, 0)]
        entered[rs, cs] = False
    stale = np.zeros((nr, nc), np.bool_)
    stale[:, -1] = True
    stale[-1, :] = True
    stale[:, :-1] |= entered[:, 1:]
    stale[:-1, :] |= entered[1:, :]
    marks[stale & (marks != 0)] = 1


class Timers:
    """Wall time per phase [s] and the number of physics steps, accumulated
    since the last :meth:`reset`, measured inside the compiled step:
    ``mujoco`` (``mj_step1`` + ``mj_step2``), ``contact`` (geom poses,
    footprints, contact laws, reactions), ``carpet`` (the soil's own
    step); ``soil`` = contact + carpet; ``refinement``."""

    def __init__(self, acc):
        self._acc = acc

    mujoco = property(lambda self: float(self._acc[A_MUJOCO]))
    contact = property(lambda self: float(self._acc[A_CONTACT]))
    carpet = property(lambda self: float(self._acc[A_CARPET]))
    refinement = property(lambda self: float(self._acc[A_REFINE]))
    soil = property(lambda self: self.contact + self.carpet)
    steps = property(lambda self: int(self._acc[A_STEPS]))

    def reset(self):
        for a in (A_MUJOCO, A_CONTACT, A_CARPET, A_REFINE, A_STEPS):
            self._acc[a] = 0.0

    def as_dict(self):
        ph = dict(mujoco=self.mujoco, soil=self.soil, refinement=self.refinement)
        total = sum(ph.values())
        out = {f"{k}_s": v for k, v in ph.items()}
        out.update(contact_s=self.contact, carpet_s=self.carpet, steps=self.steps)
        out.update({f"share_{k}": (v / total if total else 0.0) for k, v in ph.items()})
        return out


def _margins(margin_cells):
    """(fewest, most) cells around the contacts: an int is a fixed margin."""
    if isinstance(margin_cells, (tuple, list, np.ndarray)):
        if len(margin_cells) != 2:
            raise ValueError(f"margin_cells = {margin_cells!r}: an int, or (fewest, most) cells")
        lo = v.positive_int("margin_cells[0]", margin_cells[0], minimum=0)
        hi = v.positive_int("margin_cells[1]", margin_cells[1], minimum=lo)
        return lo, hi
    m = v.positive_int("margin_cells", margin_cells, minimum=0)
    return m, m


def tangent_mobility(model, data, geom_ids, grb) -> np.ndarray:
    """(G,) [1/kg] the most inverse effective mass ``t^T J M^-1 J^T t`` a
    tangential contact force can meet on each geom: over the points where
    the soil can touch it (its centre and the six ends of its bounding
    sphere's axes, radius ``grb`` [m]) and the three world directions ``t``,
    with ``J`` the point's translational Jacobian and ``M`` the joint-space
    inertia (armature included) at the current pose, plus ``dt`` times the
    joints' damping where MuJoCo's integrator takes it implicitly. 0 for a geom that
    cannot move. The largest mobility is the lightest response: the implicit
    tangential law is then, if anything, softer than it needs to be."""
    d = mujoco.MjData(model)
    d.qpos[:] = data.qpos
    d.qvel[:] = 0.0
    mujoco.mj_forward(model, d)
    nv = model.nv
    out = np.zeros(len(geom_ids))
    if nv == 0:
        return out
    jacp = np.zeros((3, nv)); jacr = np.zeros((3, nv))
    # MuJoCo integrates the joints' damping implicitly (Euler, implicit,
    # implicitfast): a step answers a force through M + dt B, B the damping
    full = np.zeros((nv, nv))
    mujoco.mj_fullM(model, d, full)
    if model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        full[np.diag_indices(nv)] += model.opt.timestep * model.dof_damping
    minv = np.linalg.inv(full)
    for k, g in enumerate(geom_ids):
        b = int(model.geom_bodyid[g])
        c = d.geom_xpos[g]
        best = 0.0
        for off in ([0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1],
                    [0, 0, -1]):
            mujoco.mj_jac(model, d, jacp, jacr, c + grb[k] * np.array(off, float), b)
            minv_j = jacp @ minv                          # rows: (M^-1 J^T t)^T
            best = max(best, float(np.max((jacp * minv_j).sum(axis=1))))
        out[k] = best
    return out


def _bounding_radius(gtype, size):
    """Radius [m] of the sphere about the geom's centre that holds it."""
    r, h, c = size
    if gtype == G.SPHERE:
        return r
    if gtype == G.CAPSULE:
        return r + h
    if gtype == G.CYLINDER:
        return math.hypot(r, h)
    if gtype == G.BOX:
        return math.sqrt(r * r + h * h + c * c)
    return max(r, h, c)                      # ellipsoid


#: ``storage="auto"`` tiles a grid of more surface nodes than this: 2^20
#: (20 m x 20 m at 2 cm) takes ~0.4 GB and ~1 s to attach dense, and its
#: rows are far apart in memory (each row of a domain on other pages); a
#: tiled window around a small vehicle is ~10^5 nodes whatever the terrain
#: (bench/bench_terrain_size.py)
TILED_ABOVE = 1 << 20
#: a tiled window's room for travel on each side before it shifts [tiles]
WINDOW_TRAVEL = 2

#: memory [bytes] a :class:`SoilCoupling` adds per surface node of its
#: carpet: cgeom (int64), st (3), ft (3), dbest, bias (rest_top is a view of
#: the top layer's rest heights)
BYTES_PER_CELL = (1 + 3 + 3 + 1 + 1) * 8


class SoilCoupling:
    """The soil under a MuJoCo model, advanced with it. Made by :func:`attach`."""

    def __init__(self, model, data, carpet: Carpet, geom_ids, *, contact_stiffness=None,
                 margin_cells=MARGIN_CELLS, report=None, refinement=None, refine_every=1,
                 bulldozing=None):
        self.model = model
        self.data = data
        self.carpet = carpet
        p = carpet.model.params
        self.geom_ids = np.asarray(geom_ids, dtype=np.int64)
        self.geom_body = model.geom_bodyid[self.geom_ids].astype(np.int64)
        self.gtype = model.geom_type[self.geom_ids].astype(np.int64)
        self.gsize = np.ascontiguousarray(model.geom_size[self.geom_ids], dtype=np.float64)
        self.grb = np.array([_bounding_radius(t, s) for t, s in zip(self.gtype, self.gsize)])
        ng = len(self.geom_ids)
        self.gpos = np.zeros((ng, 3)); self.gmat = np.zeros((ng, 9))
        self.gvel = np.zeros((ng, 3)); self.gomg = np.zeros((ng, 3))
        self.kn = (CONTACT_STIFFNESS_RATIO * p.k_vert if contact_stiffness is None
                   else v.positive("contact_stiffness", contact_stiffness, "Pa/m"))
        self.cn_visc = 2.0 * math.sqrt(self.kn * p.areal_density)
        self.kt = TANGENT_STIFFNESS_RATIO * p.k_horiz
        self.ct_visc = 2.0 * 0.5 * math.sqrt(self.kt * p.areal_density)
        self.mu = p.contact_friction
        #: (G,) [1] per soil mass in contact: A (dt c_t + dt^2 k_t) / M_eff, the
        #: implicit tangential law's share of the body's response (see
        #: _contact_prepare and tangent_mobility)
        self.gmob = np.zeros(len(self.geom_ids))
        self._mobility_stale = True        # computed at the first step (update_mobility)
        self._bcnt = np.zeros((model.nbody, 2))
        #: [N] the contact's adhesion per soil mass (see CONTACT_ADHESION_RATIO)
        self.adhesion = CONTACT_ADHESION_RATIO * p.cohesion * carpet.model.cell_area
        cm = carpet.model
        shp = (cm.ny, cm.nx)
        self.cgeom = np.full(shp, -1, dtype=np.int64)
        self.st = np.zeros((3,) + shp)
        self.ft = np.zeros((3,) + shp)
        self.rest_top = np.ascontiguousarray(cm.rest_z[-1])
        # geoms whose box is above this never touch the soil (heave allowance 5 cm)
        self.zmax_soil = float(cm.rest_z[-1].max()) + 0.05
        self.grect = np.zeros((ng, 4), dtype=np.int64)   # footprints (rows j0:j1, cols i0:i1)
        self.dbest = np.zeros(shp)
        #: (fewest, most) cells of soil integrated around the masses in contact
        self.margin = _margins(margin_cells)
        #: (A, 4) soil kept awake whatever the geoms do (rows j0:j1, columns
        #: i0:i1; an empty row: none): the hook of :mod:`mjsoil.cosim.hybrid`
        self.awake = np.zeros((1, 4), dtype=np.int64)
        self.rects = np.zeros((ng + 1 + len(self.awake), 4), dtype=np.int64)   # active domains
        self.wrench_body = np.zeros((model.nbody, 6))
        self.wrench_geom = np.zeros((ng, 6))
        self.soil_force = np.zeros(3)
        self.report = report or {}
        # the soil's substeps inside one MuJoCo step: the tangential spring is
        # explicit and counts in the bound (the normal contact is implicit)
        dt = model.opt.timestep
        self._opt, self._dt = model.opt, dt
        bound_t = 2.0 * math.sqrt(p.areal_density / self.kt)
        self.substeps = max(carpet.substeps_for(dt), int(math.ceil(dt / (SAFETY * bound_t))))
        self.h = dt / self.substeps
        self.bias = np.zeros(shp)
        self.refinement = refinement
        self.refine_every = int(refine_every)
        self._refine_wrench = np.zeros((ng, 6))
        self._soil_bodies = np.unique(self.geom_body)
        mass = float(model.body_subtreemass[0])
        #: the most net work [J] the soil may give the bodies before the
        #: coupling is declared unstable (a passive soil only takes energy)
        self.work_limit = max(2.0, 0.02 * mass * p_gravity(model))
        # everything the compiled step reads and writes (see _soil_step)
        self._acc = np.zeros(N_ACC)
        self.timers = Timers(self._acc)
        self._body_work = np.zeros(model.nbody)
        self._twist = np.zeros((len(self._soil_bodies), 6))
        self._last_wrench = np.zeros((len(self._soil_bodies), 6))
        self._warn_seen = np.zeros(len(data.warning.number), dtype=np.int64)
        self._wsum = np.zeros((ng, 6))
        self._ts = _mjc.clock_buffer()
        self._cs = carpet.kernel_args()
        self._gpos0 = np.zeros((ng, 3))
        self._gold = np.zeros((ng, 4), dtype=np.int64)
        self._cbox = np.zeros((ng, 4), dtype=np.int64)     # contact boxes
        self._act_work = np.zeros((2, model.nu))            # per actuator: positive, signed
        self._gdom = np.zeros((ng, 16), dtype=np.int64)    # each geom's active domain (_domains)
        #: (ny, nx) the rigid substratum's height [m], which holds the geoms too
        self._sub = np.ascontiguousarray(cm.substratum, dtype=np.float64)
        self._rock_force = np.zeros(3)   # the substratum's force on the bodies [N]
        self._geo = (self.geom_ids, self.geom_body, np.ascontiguousarray(model.body_rootid,
                     dtype=np.int64), self.gtype, self.gsize, self.grb, self.gpos, self._gpos0,
                     self.gmat, self.gvel, self.gomg, self._soil_bodies)
        self._mjd = (data.geom_xpos, data.geom_xmat, data.cvel, data.subtree_com, data.xipos,
                     data.xfrc_applied, data.warning.number, data.actuator_force,
                     data.actuator_velocity)
        #: the user's own xfrc_applied of the soil bodies as a step() call began
        self._user_xfrc = np.zeros((len(self._soil_bodies), 6))
        ts_ = carpet.tiles
        #: the tiles (``_mark_tile`` nodes a side) the steps wrote (uint8, tile
        #: rows x tile columns; see _mark_tiles): a tiled soil's window shifts
        #: move only those, and the passive-soil check sums the soil's energy
        #: over those only (the rest holds the zero state: a check costs the
        #: soil touched, not the grid)
        self._mark_tile = _tiles.TILE if ts_ is None else ts_.tile
        self._tile_marks = np.zeros((-(-cm.ny // self._mark_tile), -(-cm.nx // self._mark_tile)),
                                    np.uint8)
        #: each tile's share of the soil's energy at the last check [J]
        #: (:meth:`Carpet.mechanical_energy` with ``cache``)
        self._energy_cache = np.zeros(self._tile_marks.shape)
        if ts_ is None:
            carpet.mark_nonzero(self._tile_marks, self._mark_tile)
        self._work = (self.grect, self._gold, self.rects, self.dbest, self.cgeom, self.st,
                      self.ft, self.bias, self.wrench_body, self.wrench_geom, self.soil_force,
                      carpet.world_force, self._twist, self._last_wrench, self._body_work,
                      self._warn_seen, self._wsum, self._cbox, self._act_work, self._gdom,
                      self._sub, self._rock_force, self.gmob, self._bcnt,
                      np.zeros((ng, 9)), self.awake, self._tile_marks)
        self._par = np.array([dt, cm.cell_area, self.kn, self.cn_visc, self.kt, self.ct_visc,
                              self.mu, self.zmax_soil, self.work_limit, WAKE_SPEED,
                              self.adhesion, float(self._sub.max())])
        self._ipar = np.array([self.substeps, self.margin[0], cm.dims == 2,
                               refinement is not None, 0, 0, self.margin[1], 0, 0, 0, 0, 0, 0,
                               self._mark_tile], dtype=np.int64)
        assert len(self._ipar) == N_IPAR
        self.tiles = carpet.tiles
        if self.tiles is not None:
            self._init_tiles()
        # bulldozing (off: placeholders of the same types, the same compiled step)
        bp = _bulldozing.params_from(bulldozing)
        #: the :class:`mjsoil.soil.bulldozing.Bulldozing` state, or None (off)
        self.bulldozing = None if bp is None else _bulldozing.Bulldozing(carpet, bp, ng)
        if self.bulldozing is not None:
            self._ipar[I_BULL] = 1
            bull = self.bulldozing.args()
        else:
            e2 = np.zeros((0, 0))
            bull = (e2, e2, e2, e2, e2, np.zeros(_bulldozing.K.N_BPAR),
                    np.zeros(_bulldozing.K.N_BACC), np.zeros(0), e2, e2)
        self._args = _pack(_mjc.STEP1, _mjc.STEP2, model._address, data._address, _mjc.CLOCK,
                           self._ts, self._cs, cm.x, cm.y, self.rest_top, self._geo, self._mjd,
                           self._work, self._par, self._ipar, self._acc, self._user_xfrc, bull)
        self._entry = None
        self._check_every = max(1, int(round(ENERGY_CHECK_PERIOD / dt)))
        self._unchecked = 0
        self._work_at_check = 0.0      # soil_work at the last soil-side check [J]
        self._soil_e0 = self._soil_energy()
        self._hint = (f"the soil forces reach the bodies explicitly, once per physics step: "
                      f"lower model.opt.timestep (now {dt} s) or the contact stiffness "
                      f"(contact_stiffness, now {self.kn:.3g} Pa/m)")
        self._sync_warnings()

    # -- stepping --------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance model and soil by ``n`` physics steps (controls held).

        The steps run in one compiled call: ``mj_step1`` -> soil -> ``mj_step2``
        each, with no Python in between (MuJoCo's C library is called
        directly). With the refinement surface on, or where that library is
        not available, each step goes through Python instead: same results.

        Wrenches the user put in ``data.xfrc_applied`` act at every step
        together with the soil's, and read back unchanged once it returns.
        """
        n = int(n)
        if n <= 0:
            return
        # (model.opt kept: each model.opt costs a new look-up, ~0.4 us)
        if self._opt.timestep != self._dt:
            raise ValueError(
                f"model.opt.timestep changed from {self._dt} s (at attach) to "
                f"{self._opt.timestep} s: the soil's substeps and stability bound were "
                f"chosen for the first; attach the soil again after changing the time step")
        if self.refinement is None and _mjc.AVAILABLE:
            self._compiled(n, True, True)
        else:
            for _ in range(n):
                self._python_step()
        self._unchecked += n
        # also as soon as the bodies have given the soil more than the
        # allowance since the last check (an impact, a plough): that is when
        # energy can appear in the soil, and a check then is one pass over
        # the soil per work_limit of energy handed over, not per step
        # (a check sums again the tiles the steps wrote since the last one;
        # the periodic one also looks for soil written elsewhere, a pass
        # over the whole soil: a driving rover asks every ~0.2 s)
        periodic = self._unchecked >= self._check_every
        if periodic or self._work_at_check - float(self._acc[A_WORK]) > self.work_limit:
            self._unchecked = 0
            self._work_at_check = float(self._acc[A_WORK])
            self.check_soil_energy(full=periodic)

    def _soil_energy(self, full=False) -> float:
        """The soil's mechanical energy [J] (the window's, on a tiled soil),
        summed tile by tile over the tiles marked (those the steps wrote,
        and those whose state was not zero at the last reset; the others
        hold the zero state, whose energy is 0), each tile's sum kept until
        the steps write it again (:meth:`Carpet.mechanical_energy` with
        ``marks`` and ``cache``): the whole soil's energy to round-off, for
        a pass over the tiles written since the last call. ``full``: every
        marked tile summed again, and first the tiles not marked whose state
        is not zero (written by hand) marked (a pass over the whole soil)."""
        car = self.carpet
        if full:
            mk = self._tile_marks
            mk[mk != 0] = 1
            car.mark_nonzero(mk, self._mark_tile)
        return car.mechanical_energy(marks=self._tile_marks, tile=self._mark_tile,
                                     cache=self._energy_cache)

    def check_soil_energy(self, full: bool = True) -> None:
        """The passive-soil check on the soil's side: its mechanical energy
        (kinetic + elastic + potential, :meth:`Carpet.mechanical_energy`) can
        grow only by the work the bodies did on it (the soil's work on them
        with its sign changed: the contacts' own losses make that an upper
        bound), within :attr:`work_limit`. Run every ENERGY_CHECK_PERIOD
        of simulated time by :meth:`step`. Raises SoilDivergenceError naming
        what grew and where. With the refinement surface on, its weight on
        the carpet also does work: not checked. The soil's energy is summed
        again over the tiles the steps wrote since the last check only
        (:meth:`_soil_energy`); ``full`` False: without looking for soil
        written elsewhere (a pass over the whole soil), a check that costs
        the soil the bodies moved, not the grid."""
        if self.refinement is not None:
            return
        car = self.carpet
        gain = self._soil_energy(full) - self._soil_e0
        given = -self.soil_work
        if gain <= given + self.work_limit:
            return
        cm, st = car.model, car.state
        sp = np.sqrt((st.vel ** 2).sum(axis=0))
        l, j, i = np.unravel_index(int(np.argmax(sp)), sp.shape)
        raise SoilDivergenceError(
            f"the soil's energy grew by {gain:.3g} J by t = {self.data.time:.3f} s (kinetic "
            f"{car.kinetic_energy():.3g} J), more than the {given:.3g} J the bodies did on it "
            f"(limit {self.work_limit:.3g} J over that): energy from nowhere in the soil. "
            f"Fastest mass (layer {l}, row {j}, col {i}) at x = {cm.x[i]:.3f} m, "
            f"y = {cm.y[j]:.3f} m: {sp[l, j, i]:.3g} m/s, plastic slip {st.slip[l, j, i]:.3g} m")

    def update_mobility(self) -> None:
        """Recompute the bodies' tangential mobility (:func:`tangent_mobility`,
        the implicit tangential law's share of each geom's response) from the
        model's current masses, inertias and damping and the current pose.
        Done at the first step after attach and after :meth:`reset`, so
        that an episode does not depend on the previous one (domain
        randomisation rescales masses between episodes); call it after
        changing ``model.body_mass``/``body_inertia`` mid-run."""
        m, dt = self.model, self.model.opt.timestep
        self.gmob[:] = (tangent_mobility(m, self.data, self.geom_ids, self.grb)
                        * self.carpet.model.cell_area * (dt * self.ct_visc + dt ** 2 * self.kt))
        self._mobility_stale = False

    def _compiled(self, n, do1, do2):
        if self._mobility_stale:
            self.update_mobility()
        if self._entry is None:
            # the first call goes through numba's dispatcher (compiles or loads
            # _run_packed); later ones call the compiled function's entry
            # point directly: the arguments' types never change, so the
            # dispatcher's type resolution is skipped
            args = (n, do1, do2, self._args)
            status, done, detail = _run_packed(*args)
            cres = _run_packed.overloads.get(tuple(_run_packed.typeof_pyval(a) for a in args))
            self._entry = getattr(cres, "entry_point", None) or _run_packed
        else:
            status, done, detail = self._entry(n, do1, do2, self._args)
        self.carpet.state.time += done * self._dt
        while status == NEED_SHIFT:
            self._shift_window()
            n -= done
            if n <= 0:
                return
            status, done, detail = self._entry(n, do1, do2, self._args)
            self.carpet.state.time += done * self._dt
        if status != OK:
            self._raise(status, detail)

    def _python_step(self):
        """One physics step with MuJoCo called from Python, and the
        refinement surface (if on) between the soil and ``mj_step2``."""
        if self._mobility_stale:
            self.update_mobility()
        m, d = self.model, self.data
        b = self._soil_bodies
        t0 = time.perf_counter()
        mujoco.mj_step1(m, d)
        self._acc[A_MUJOCO] += time.perf_counter() - t0
        # keeps the user's xfrc_applied in _user_xfrc, leaves user + soil there
        self._compiled(1, False, False)
        try:
            if self.refinement is not None:
                t1 = time.perf_counter()
                if self.timers.steps % self.refine_every == 0:
                    self._refine()
                else:
                    self._add_refinement_pushes()
                d.xfrc_applied[b] = self._user_xfrc + self.wrench_body[b]
                self._last_wrench[:] = self.wrench_body[b]
                self._acc[A_REFINE] += time.perf_counter() - t1
            t2 = time.perf_counter()
            mujoco.mj_step2(m, d)
            self._acc[A_MUJOCO] += time.perf_counter() - t2
        finally:
            d.xfrc_applied[b] = self._user_xfrc
        w = _after_step2(self._mjd, self._work, self._par, self._acc)
        if w >= 0:
            self._raise(MUJOCO_BAD, w)
        if self.tiles is not None and _near_window_edge(self.grect, self.rects, self._ipar):
            self._shift_window()

    def after_step2(self) -> None:
        """The step's bookkeeping once the caller's own ``mj_step2`` is done
        (after ``_compiled(1, False, False)``: the hybrid's step); raises
        SoilDivergenceError on a MuJoCo bad-state warning."""
        w = _after_step2(self._mjd, self._work, self._par, self._acc)
        if w >= 0:
            self._raise(MUJOCO_BAD, w)

    def _raise(self, status, detail):
        d = self.data
        if status == SOIL_DIVERGED:
            self.carpet._diverged(detail, self.h)
        if status == MUJOCO_BAD:
            name = mujoco.mjtWarning(detail).name
            raise SoilDivergenceError(
                f"MuJoCo state diverged at t = {d.time:.4f} s ({name}, dof "
                f"{d.warning[detail].lastinfo}; MuJoCo reset its state); {self._hint}")
        if status == SOIL_GAVE_ENERGY:
            b = int(np.argmax(self._body_work))
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body {b}"
            raise SoilDivergenceError(
                f"the soil gave {self.soil_work:.3g} J to the bodies by t = {d.time:.3f} s "
                f"(most to {name!r}: {self._body_work[b]:.3g} J; a passive soil can only take "
                f"energy, limit {self.work_limit:.3g} J): the coupling is unstable; "
                f"{self._hint}")

    @property
    def soil_work(self) -> float:
        """Net work [J] of the soil on the bodies since :meth:`reset` (it
        should stay negative: the soil is passive)."""
        return float(self._acc[A_WORK])

    @property
    def motor_work(self) -> float:
        """Work [J] the actuators put in since :meth:`reset`: the sum over
        actuators and steps of max(force x velocity, 0) dt."""
        return float(self._acc[A_MOTOR])

    @property
    def actuator_work(self) -> np.ndarray:
        """(2, nu) work [J] of each actuator since :meth:`reset`: row 0 the
        positive part (sum of max(force x velocity, 0) dt), row 1 the signed
        total."""
        return self._act_work.copy()

    @property
    def geom_wrench_sum(self) -> np.ndarray:
        """(G, 6) sum over the steps since :meth:`reset` of each soil geom's
        wrench (:meth:`geom_wrench`) [N, N m]: divide by a step count for a
        mean over those steps."""
        return self._wsum.copy()

    @property
    def world_force(self) -> np.ndarray:
        """(3,) force [N] of the fixed world on the soil during the last
        physics step, the mean over its substeps, as the soil kernel reports
        it (:func:`carpet_region`'s ``diag``): the anchors, the substratum
        and rock (with what a body pressing a mass on the rock puts on it),
        the anchors' viscosity. With the masses stepped, their weight, the
        user's ``carpet.f_ext`` and the bodies' reaction it balances the
        soil's momentum: Δp = dt (W + F_ext + world_force - F_on_bodies)."""
        return self.carpet.world_force.copy()

    @property
    def rock_force(self) -> np.ndarray:
        """(3,) force [N] of the rigid substratum on the bodies during the
        last physics step (mean over its substeps): where the soil under a
        body was pushed away, the rock holds it (its reaction is the fixed
        world's, not the soil's). The bodies' soil wrench includes it:
        ``wrench_body`` = the soil masses' forces + ``rock_force``."""
        return self._rock_force.copy()

    @property
    def nrect(self) -> int:
        """Number of active domains at the last step."""
        return int(self._ipar[I_NRECT])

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

    def _sync_warnings(self):
        self._warn_seen[:] = self.data.warning.number

    # -- the tiled soil's window ----------------------------------------
    def _init_tiles(self):
        """A tiled soil: the coupler's per-node arrays move with the window
        (the contact memory is stored with the tiles; ``dbest`` is rewritten
        before it is read, ``bias`` is the refinement's, off here), and its
        guard keeps every footprint and domain :attr:`window_guard` cells
        from a window edge that can move (the rest of the grid beyond it)."""
        t = self.tiles
        cm = self.carpet.model
        if not (np.shares_memory(self.rest_top, cm.rest_z) and np.shares_memory(self._sub,
                                                                               cm.substratum)):
            raise RuntimeError("tiled soil: rest_top and the substratum must be the model's")
        t.register("cgeom", self.cgeom, -1, True)
        t.register("st", self.st, 0.0, True)
        t.register("ft", self.ft, 0.0, True)
        t.register("dbest", self.dbest, 0.0, False)
        t.register("bias", self.bias, 0.0, False)
        # a domain grows at most margin[1] cells past its contact box, which
        # lies in the footprint; the footprint's first box (before its cut to
        # the bounding sphere, _footprints) is at most the bounding radius
        # wider; 2 cells for the motion of one step
        reach = int(math.ceil(float(self.grb.max()) / cm.dx))
        #: [cells] the least distance of a footprint or domain to a window
        #: edge that can move, kept by shifting the window
        self.window_guard = self.margin[1] + reach + 2
        self._ipar[I_TILED] = 1
        self._ipar[I_TILE] = t.tile
        t.use_marks(self._tile_marks)
        self._window_changed()

    def _window_changed(self):
        """The window's guard bounds and its culling heights, after a shift."""
        t = self.tiles
        g = self.window_guard
        ny, nx = t.shape
        oj, oi = t.origin
        self._ipar[I_WJ0] = g if oj > 0 else -1
        self._ipar[I_WJ1] = ny - g if oj + ny < t.grid[0] else ny + 1
        self._ipar[I_WI0] = g if oi > 0 else -1
        self._ipar[I_WI1] = nx - g if oi + nx < t.grid[1] else nx + 1
        self.zmax_soil = float(self.rest_top.max()) + 0.05
        self._par[P_ZMAX] = self.zmax_soil
        self._par[P_SUBTOP] = float(self._sub.max())

    def shift_window(self, dtj: int, dti: int) -> None:
        """Move a tiled soil's window by ``dtj`` tile rows and ``dti`` tile
        columns now (it follows the bodies by itself; this forces a shift,
        e.g. to test that one changes nothing). Refused where a footprint
        or domain would come within :attr:`window_guard` cells of a window
        edge that can move."""
        if self.tiles is None:
            raise ValueError("shift_window: this soil is dense (storage='dense'), it has no window")
        t = self.tiles
        ny, nx = t.shape
        dj, di = int(dtj) * t.tile, int(dti) * t.tile
        boxes = [b for b in self.grect if b[1] > b[0] and b[3] > b[2]]
        boxes += [b for b in self.rects[:self.nrect]]
        g = self.window_guard
        for b in boxes:
            if (b[0] - dj < g and t.origin[0] + dj > 0 or b[1] - dj > ny - g
                    and t.origin[0] + dj + ny < t.grid[0] or b[2] - di < g
                    and t.origin[1] + di > 0 or b[3] - di > nx - g
                    and t.origin[1] + di + nx < t.grid[1]):
                raise ValueError(f"shift_window({dtj}, {dti}): the bodies' soil (window rows "
                                 f"{b[0]}:{b[1]}, columns {b[2]}:{b[3]}) would come within "
                                 f"{g} cells of the window's edge")
        self._shift_by(int(dtj), int(dti))

    def _shift_by(self, dtj, dti):
        """Shift by whole tiles, with the index-based state; the energy
        balance rebased by the energy of the soil that left the window and
        of the soil that entered it (at rest, tile by tile: the links across
        tile edges left out, elastic energies of links at rest, far below
        :attr:`work_limit`)."""
        t = self.tiles
        dj, di = int(dtj) * t.tile, int(dti) * t.tile
        g = self.grect
        live = (g[:, 1] > g[:, 0]) & (g[:, 3] > g[:, 2])
        box = ((int(g[live, 0].min()), int(g[live, 1].max()), int(g[live, 2].min()),
                int(g[live, 3].max())) if live.any() else (0, 0, 0, 0))
        t.shift(dtj, dti, live=box)
        _shift_energy_cache(self._energy_cache, self._tile_marks, dtj, dti)
        self._move_indices(dj, di)
        e_out, e_in = t.last_energy
        self._soil_e0 += e_in - e_out
        self._window_changed()

    def _shift_window(self):
        """Move a tiled soil's window by whole tiles along an axis where the
        footprints or domains reached its guard, as far as the guard allows
        (the bodies go on that way: the whole window ahead of them, the
        fewest shifts), and every index-based state with it: footprints,
        domains, contact boxes (values, not recomputed: the same bits as a
        dense grid). The soil's energy balance is rebased: the energy of the
        soil that left and entered the window (at rest) is not the bodies'."""
        t = self.tiles
        tile = t.tile
        ny, nx = t.shape
        boxes = [b for b in self.grect if b[1] > b[0] and b[3] > b[2]]
        boxes += [b for b in self.rects[:self.nrect]]
        if not boxes:
            return
        bb = np.array(boxes)
        g = self.window_guard
        oj, oi = t.origin
        shift = []
        for lo, hi, o, n, gn, axis in ((bb[:, 0].min(), bb[:, 1].max(), oj, ny, t.grid[0], "y"),
                                       (bb[:, 2].min(), bb[:, 3].max(), oi, nx, t.grid[1], "x")):
            # the tiles it may move by: the boxes keep the guard from every
            # edge that can move on (not the grid's own), centred as well as
            # that allows
            want = int(round((0.5 * (lo + hi) - n / 2) / tile))
            span = n // tile + 2
            ok = [k for k in range(max(want - span, -(o // tile)),
                                   min(want + span, (gn - n - o) // tile) + 1)
                  if (o + k * tile == 0 or lo - k * tile >= g)
                  and (o + k * tile + n == gn or hi - k * tile <= n - g)]
            if not ok:
                raise SoilDivergenceError(
                    f"the bodies' soil spans window cells {lo}:{hi} along {axis} at t = "
                    f"{self.data.time:.3f} s, more than the tiled window of {n} cells can "
                    f"follow (guard {g} cells each side): attach with storage='dense', or a "
                    f"model whose soil geoms stay within {(n - 2 * g - tile) * t.cell:.3g} m")
            if hi > n - g and o + n < gn:
                # the bodies near the far edge (going on that way): as far as
                # the guard lets them, the window's whole length ahead
                shift.append(max(ok))
            elif lo < g and o > 0:
                shift.append(min(ok))
            else:
                shift.append(0 if 0 in ok else min(ok, key=lambda k: abs(k - want)))
        dtj, dti = shift
        if dtj == 0 and dti == 0:
            return
        self._shift_by(dtj, dti)

    def _move_indices(self, dj, di):
        """Index-based state (window rows and columns) after the window moved
        by ``dj`` rows, ``di`` columns: footprints, domains, contact boxes."""
        d = np.array([dj, dj, di, di], dtype=np.int64)
        for arr in (self.grect, self._gold, self.rects):
            live = (arr[:, 1] > arr[:, 0]) & (arr[:, 3] > arr[:, 2])
            arr[live] -= d
        live = (self._cbox[:, 1] > self._cbox[:, 0]) & (self._cbox[:, 3] > self._cbox[:, 2])
        self._cbox[live] -= d
        live = (self._gdom[:, 1] > self._gdom[:, 0]) & (self._gdom[:, 3] > self._gdom[:, 2])
        self._gdom[np.ix_(live, [0, 1, 2, 3])] -= d
        self._gdom[np.ix_(live, [8, 9, 10, 11])] -= d

    # -- state -----------------------------------------------------------
    def reset(self) -> None:
        """Pristine soil, no contact memory, energy and work counters at
        zero, timers reset (the MuJoCo state, ``xfrc_applied`` included, is
        the caller's)."""
        self.carpet.reset()
        self._mobility_stale = True        # masses or pose may change before the next step
        if self.tiles is not None:
            self._window_changed()
        self.cgeom[:] = -1
        self.st[:] = 0.0
        self.ft[:] = 0.0
        self._bcnt[:] = 0.0
        self.grect[:] = 0
        self._gdom[:] = 0
        self._ipar[I_NRECT] = 0
        self._ipar[I_HAVE] = 0
        self.bias[:] = 0.0
        self._acc[:] = 0.0
        self._body_work[:] = 0.0
        self._wsum[:] = 0.0
        self._act_work[:] = 0.0
        self._unchecked = 0
        self._work_at_check = 0.0
        # (a carpet's pristine state need not be zero: the hybrid's settled one)
        self._tile_marks[...] = 0
        self._energy_cache[...] = 0.0
        self._soil_e0 = self._soil_energy(full=True)
        self._sync_warnings()
        if self.refinement is not None:
            self.refinement.reset()
        if self.bulldozing is not None:
            self.bulldozing.reset()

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

    def sinkage_by_group(self, owner, out: np.ndarray) -> np.ndarray:
        """Deepest soil sinkage [m] under groups of soil geoms (e.g. the geoms
        of each wheel), written into ``out`` (K,): ``owner`` (G,) int64 gives
        each soil geom's group in 0..K-1, or -1 (single-layer carpets)."""
        _deepest(self.grect, self.cgeom, self.carpet.state.u[2, -1], owner, out)
        return out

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


def _check_gravity(gvec) -> None:
    """The soil's weight, the normal load of its Mohr-Coulomb yield and the
    carpet's anchors all act along -z, so gravity must point straight down.
    A tilted gravity (a common MuJoCo way to make a slope) is the same scene
    as gravity along -z on a terrain inclined by the tilt, everything turned
    by that angle: the error names that terrain. Tilts below 1e-9 rad (the
    round-off of a rotated vector) count as none."""
    gx, gy, gz = (float(a) for a in gvec)
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    horiz = math.hypot(gx, gy)
    shown = "(" + ", ".join(f"{a:.4g}" for a in (gx, gy, gz)) + ")"
    if not math.isfinite(g) or g == 0.0 or (gz >= 0.0 and horiz <= 1e-9 * g):
        raise ValueError(f"model.opt.gravity = {shown} m/s^2 is invalid: the soil needs gravity "
                         f"pointing down, (0, 0, -g) with g > 0, e.g. (0, 0, -9.81)")
    if horiz <= 1e-9 * g:
        return
    tilt = math.degrees(math.atan2(horiz, -gz))
    # gravity pulls toward azimuth atan2(gy, gx): the equivalent ground
    # descends that way, i.e. rises toward the opposite azimuth
    rise = math.degrees(math.atan2(-gy, -gx)) % 360.0
    head = (f"model.opt.gravity = {shown} m/s^2 tilts {tilt:.4g} deg from -z (it pulls toward "
            f"azimuth {math.degrees(math.atan2(gy, gx)) % 360.0:.4g} deg, 0 = +x): the soil "
            f"needs gravity along -z (its weight, Mohr-Coulomb normal load and anchors act "
            f"along -z)")
    if tilt >= 80.0:
        raise ValueError(f"{head}; a slope steeper than 80 deg is not a soil terrain")
    if min(rise, 360.0 - rise) < 1e-6:
        terrain = f"terrain='slope:{tilt:.4g}'"
    elif abs(rise - 180.0) < 1e-6:
        terrain = f"terrain='slope:{-tilt:.4g}'"
    else:
        terrain = f"terrain=mjsoil.soil.terrain.slope({tilt:.4g}, azimuth_deg={rise:.4g})"
    raise ValueError(f"{head}. For the same slope use {terrain} with model.opt.gravity = "
                     f"(0, 0, {-g:.4g}), the vehicle's starting pose turned onto the slope")


def p_gravity(model) -> float:
    return float(-model.opt.gravity[2])


def attach(model, data, preset=None, terrain=None, *, kind="carpet", grain_radius=None, depth=None,
           cell=None, extent=None, dims=None,
           width=None, geoms=None, group=None, layers=1, contact_stiffness=None,
           margin_cells=None, dtype=np.float64, refinement=None,
           bulldozing=None, accuracy=None, grains=None, grain_preset=None,
           grain_top=None, storage="auto") -> SoilCoupling:
    """Lay a soil under a MuJoCo model and couple them.

    Settings may come from the MJCF (``<custom>`` fields ``mjsoil/preset``,
    ``mjsoil/terrain``, ``mjsoil/cell``, ``mjsoil/extent``, ``mjsoil/dims``,
    ``mjsoil/geoms``, ``mjsoil/width``, ``mjsoil/bulldozing``); explicit
    arguments override them.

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
    :class:`mjsoil.surface.refinement.RefinementSurface` arguments (``shape``,
    ``params``, ``mass``) plus ``rate`` [Hz], its sampling rate (default:
    every physics step; the paper ran it at 150 Hz): the paper's fine surface
    between carpet and geoms (§6), used for rendering and height queries.
    ``margin_cells``: cells of soil integrated around the masses in contact:
    an int for a fixed margin, or (fewest, most) for a margin that follows
    the soil's motion (default :data:`MARGIN_CELLS`: each side of a domain
    grows while the soil on it moves, up to the most, and shrinks back to
    the fewest once it is at rest); the rest of the soil sleeps.
    ``bulldozing``: False (default: a body's whole sinkage is compaction) or
    True (or a dict of :class:`mjsoil.soil.bulldozing.BulldozingParams`
    fields, or one): the sinkage beyond what the soil column can compact,
    ``z_c = depth (1 - ρ / ρ_max)``, and the soil carried away by shear
    slip are pushed into berms beside and ahead of the body, which relax to
    the angle of repose (the soil's friction angle); the displaced volume is
    kept. See :mod:`mjsoil.soil.bulldozing` for the formulas. Totals in
    ``soil.bulldozing`` (None when off).

    ``storage``: ``"dense"`` (the whole grid in memory), ``"tiled"`` (a
    dense window of whole tiles around the bodies that follows them, the
    rest of the soil stored per tile where it was touched and laid from the
    terrain where not: :mod:`mjsoil.soil.tiles`; 3D only, without
    refinement or bulldozing; the grid covers the extent rounded up to
    whole tiles) or ``"auto"`` (default): tiled where the dense grid would
    have more than :data:`TILED_ABOVE` surface nodes and tiling is possible,
    else dense. The choice is in ``soil.report["storage"]``.

    Gravity (``model.opt.gravity``) must point along -z: the soil's weight,
    its Mohr-Coulomb normal load and the carpet's anchors act along -z. A
    tilted gravity is refused with the equivalent terrain, e.g. gravity
    (-1.704, 0, -9.661) tilts 10 deg: ``terrain="slope:10"`` with gravity
    (0, 0, -9.81) and the vehicle placed on the slope.

    Forces of the user's own in ``data.xfrc_applied`` (a viewer's
    perturbation, a push) act together with the soil's: each step MuJoCo
    gets the user's wrench plus the soil's, and after :meth:`SoilCoupling.step`
    ``xfrc_applied`` holds the user's value again, unchanged (the soil's
    wrench is in ``soil.wrench_body``).

    ``accuracy``: None, or the relative error (0 < a <= 1) the scene may
    have: cell, margin and soil substeps are picked from the measured
    speed-against-error table for the scene's bodies (:mod:`mjsoil.cosim.accuracy`,
    scaled by the smallest wheel radius); a ``cell`` or ``margin_cells``
    given too is kept (the user's), the physics step is checked, never
    changed (a ValueError names the step needed); the choice, its expected
    error and what was kept are in ``soil.report["accuracy"]``.

    ``kind="grains"`` lays a bed of grains instead (``grain_radius`` [m],
    ``depth`` [m], ``extent``, ``dims``, ``geoms``, ``group``, a grain
    ``preset``): :func:`mjsoil.cosim.grain_coupler.attach_grains`.

    ``grains=(xmin, xmax, ymin, ymax[, zmax])`` [m] lays an agglomerate
    patch into the carpet there, only where the soil must break (a bank's
    edge): the grains rest on the carpet, lowered under the box by ``depth``
    [m] under the patch's top ``zmax``; ``grain_preset``, ``grain_radius``
    the grains' (``grain_top="terrain"``: the patch's top follows the
    terrain, a skin ``depth`` deep). Returns a :class:`mjsoil.cosim.hybrid.HybridCoupling`
    (:func:`mjsoil.cosim.hybrid.attach_hybrid`).
    """
    if grains is not None:
        if kind != "carpet":
            raise ValueError(f"kind = {kind!r} with grains=: the patch lies in a carpet; "
                             f"use kind='carpet'")
        if refinement:
            raise ValueError("refinement with grains=: the refinement surface is not laid "
                             "over a grain patch; use one or the other")
        if storage == "tiled":
            raise ValueError("storage = 'tiled' with grains=: the patch is joined to one dense "
                             "carpet grid; use storage='dense' (or 'auto')")
        from .hybrid import attach_hybrid            # carpet + grain patch (issue #13.5)

        def carpet_for(terr):
            return attach(model, data, preset, terr, cell=cell, extent=extent, dims=dims,
                          width=width, geoms=geoms, group=group, layers=layers,
                          contact_stiffness=contact_stiffness, margin_cells=margin_cells,
                          dtype=dtype, bulldozing=bulldozing, accuracy=accuracy,
                          storage="dense")             # the patch's hooks index one dense grid
        return attach_hybrid(model, data, grains, carpet_for, terrain=terrain, cell=cell,
                             grain_preset=grain_preset, grain_radius=grain_radius, depth=depth,
                             dims=dims, grain_top=grain_top)
    if grain_preset is not None or grain_top is not None:
        raise ValueError(f"grain_preset = {grain_preset!r}, grain_top = {grain_top!r}: these "
                         f"are for grains= (a grain patch) only")
    if kind != "carpet" or grain_radius is not None or depth is not None:
        from .grain_coupler import attach_grains      # the grain bed (issue #13)
        return attach_grains(model, data, kind=kind, preset=preset, grain_radius=grain_radius,
                             depth=depth, extent=extent, dims=dims, geoms=geoms, group=group,
                             terrain=terrain, contact_stiffness=contact_stiffness)
    check_integrator(model)
    gvec = np.asarray(model.opt.gravity, float)
    _check_gravity(gvec)
    preset = preset if preset is not None else (_custom(model, "mjsoil/preset") or "dry_sand")
    params = _presets.get(preset)
    terrain = terrain if terrain is not None else (_custom(model, "mjsoil/terrain") or "flat")
    terrain = _terrain.get(terrain)
    user_cell = cell
    cell = cell if cell is not None else (_custom(model, "mjsoil/cell") or 0.02)
    dims = dims if dims is not None else int(_custom(model, "mjsoil/dims") or 3)
    width = width if width is not None else (_custom(model, "mjsoil/width") or None)
    geoms = geoms if geoms is not None else _custom(model, "mjsoil/geoms")
    if bulldozing is None:
        bulldozing = _custom(model, "mjsoil/bulldozing")
    if isinstance(bulldozing, str):
        low = bulldozing.strip().lower()
        if low not in ("true", "false", "1", "0", "on", "off"):
            raise ValueError(f"mjsoil/bulldozing = {bulldozing!r} is invalid: valid values are "
                             f"true/false, 1/0, on/off")
        bulldozing = low in ("true", "1", "on")
    bulldozing_params = _bulldozing.params_from(bulldozing)    # bad values refused early
    ids = _select_geoms(model, geoms, group)
    if not ids:
        raise ValueError(f"no geom of the model can touch the soil (rule geoms={geoms!r}, "
                         f"group={group!r}): the soil touches primitive geoms (sphere, capsule, "
                         f"cylinder, box, ellipsoid) of moving bodies")
    choice = None
    if accuracy is not None:                          # issue #12: settings for an accuracy
        from . import accuracy as _accuracy
        # the user's cell (argument or MJCF) and margin are kept
        choice = _accuracy.choose(accuracy, model, ids, margin_cells=margin_cells,
                                  cell=user_cell if user_cell is not None
                                  else _custom(model, "mjsoil/cell"))
        cell, margin_cells = choice["cell"], choice["margin_cells"]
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
    if storage not in ("auto", "dense", "tiled"):
        raise ValueError(f"storage = {storage!r} is invalid: valid values are 'auto', 'dense', "
                         f"'tiled'")
    can_tile = dims == 3 and not refinement and not bulldozing_params
    if storage == "tiled" and not can_tile:
        raise ValueError(f"storage = 'tiled' needs dims = 3 (got {dims}) and neither refinement "
                         f"(got {refinement!r}) nor bulldozing (got {bulldozing!r}): their "
                         f"arrays do not follow the window; use storage='dense'")
    if storage == "auto":
        cell_ = v.positive("cell", cell, "m")
        nodes = (math.ceil((ext[1] - ext[0]) / cell_) + 1) * (
            math.ceil((ext[3] - ext[2]) / cell_) + 1 if dims == 3 else 1)
        storage = "tiled" if can_tile and nodes > TILED_ABOVE else "dense"
    if storage == "tiled":
        from ..soil import tiles as _tiles
        rb = model.geom_rbound[ids]
        focus = (float((gx[:, 0] - rb).min()), float((gx[:, 0] + rb).max()),
                 float((gx[:, 1] - rb).min()), float((gx[:, 1] + rb).max()))
        # a square window (the bodies may turn): their span plus the guard
        # (see SoilCoupling._init_tiles) and WINDOW_TRAVEL of travel on
        # each side before it shifts
        span = max(focus[1] - focus[0], focus[3] - focus[2])
        cx, cy = 0.5 * (focus[0] + focus[1]), 0.5 * (focus[2] + focus[3])
        focus = (cx - span / 2, cx + span / 2, cy - span / 2, cy + span / 2)
        lo, hi = _margins(MARGIN_CELLS if margin_cells is None else margin_cells)
        guard = (hi + math.ceil(float(rb.max()) / float(cell)) + 2) * float(cell)
        carpet = _tiles.tiled_carpet(params, terrain, extent=ext, cell=cell, focus=focus,
                                     reach=guard + WINDOW_TRAVEL * _tiles.TILE * float(cell),
                                     layers=layers, gravity=-gvec[2], dtype=dtype,
                                     extra_per_cell=BYTES_PER_CELL,
                                     what="soil window under the model")
    else:
        carpet = Carpet(params, terrain, extent=ext, cell=cell, dims=dims,
                        width=width if width is not None else 0.5, layers=layers,
                        gravity=-gvec[2], dtype=dtype, extra_per_cell=BYTES_PER_CELL,
                        what="soil grid under the model")
    # the soil is the ground: world planes and height fields stop colliding
    disabled = disable_floors(model)
    report = dict(preset=params.name, terrain=terrain.name, cell=cell, dims=dims,
                  extent=carpet.model.extent, grid=(carpet.model.ny, carpet.model.nx),
                  soil_geoms=len(ids), floor_disabled=disabled, storage=storage)
    if carpet.tiles is not None:
        tl = carpet.tiles
        report.update(grid=tl.grid, extent=(ext[0], ext[0] + cell * (tl.grid[1] - 1), ext[2],
                                            ext[2] + cell * (tl.grid[0] - 1)),
                      tiles=dict(tile=tl.tile, window=tl.shape, window_origin=tl.origin))
    refine = None
    if refinement:
        from ..surface.refinement import RefinementSurface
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
                        margin_cells=MARGIN_CELLS if margin_cells is None else margin_cells,
                        report=report, refinement=refine,
                        refine_every=every if refinement else 1,
                        bulldozing=bulldozing_params)
    report["substeps"] = soil.substeps
    report["bulldozing"] = soil.bulldozing is not None
    if choice is not None:
        if choice["substeps_factor"] > 1:
            _accuracy.set_substeps(soil, soil.substeps * choice["substeps_factor"])
        report["accuracy"] = dict(choice, substeps=soil.substeps)
    return soil
