"""A cohesionless pile's angle of repose, measured as DEM studies do it.

- :func:`lift_pile`, the "lifted cylinder" test (the one the 'sand' preset
  is calibrated on, ``params.REPOSE_TABLE``): grains settle in a vertical
  cylinder standing on the floor, the cylinder is lifted at a set speed, the
  grains run out under its rim and come to rest as a cone;
- :func:`pour_pile`, the funnel test: grains drain from a flat-bottomed
  funnel through a hole onto the floor (the poured angle of repose);
- :func:`repose_angle` fits the flanks of any settled heap.

Both run an :class:`~mjsoil.grains.Agglomerate` in 3D and return the settled
grains and the :class:`Pile` measured on them. The cylinder and the funnel
are smooth penalty walls acting on the grains through ``Agglomerate.f_ext``,
set once per step of ``dt`` from the grains' positions and velocities: an
explicit wall, stable for ``omega dt < 2`` with ``omega^2 = k_w / m``
(``k_w`` the grains' own stiffness); ``dt`` is refused above
``omega dt = 0.5``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from .agglomerate import Agglomerate
from .params import GrainParams


@dataclass(frozen=True)
class Pile:
    """A settled heap and its measured angle of repose.

    - ``angle`` [deg]: mean over the azimuthal sectors of the flank angle
      (:func:`repose_angle`); ``spread`` [deg]: the sectors' standard
      deviation; ``sectors`` [deg]: each sector's angle;
    - ``height`` [m]: the heap's top over the floor (mean of the sectors'
      peaks); ``foot`` [m]: the radius where the fitted flank meets the floor;
    - ``grains``: number of grains; ``column_height`` [m]: the settled column's
      top before the lift; ``speed`` [m/s]: the fastest grain at the end
      (the heap is at rest when this is small against ``sqrt(g d)``).
    """

    angle: float
    spread: float
    sectors: tuple
    height: float
    foot: float
    grains: int
    column_height: float
    speed: float


def repose_angle(pos, rad, centre=(0.0, 0.0), *, sectors: int = 8, lo: float = 0.2,
                 hi: float = 0.8, floor: float = 0.0):
    """Angle of repose [deg] of a heap centred on ``centre`` (x, y) [m].

    ``pos`` (n, 3) [m] grain centres, ``rad`` (n,) [m] their radii, ``floor``
    [m] the floor's height. The heap is cut into ``sectors`` equal azimuthal
    sectors and rings one mean diameter wide; the surface of a ring in a
    sector is the highest grain top ``z + r`` in it. In each sector, from the
    ring of the peak outwards, the rings whose surface lies between ``lo``
    and ``hi`` of the sector's peak height (the straight flank, without the
    rounded top and the toe's loose grains) are fitted by a straight line
    (least squares, surface against radius); the sector's angle is
    ``atan(-slope)``. Returns ``(mean, standard deviation, per-sector angles
    [deg], mean peak height [m], mean foot radius [m])``."""
    pos = v.finite_array("pos", pos)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"pos must have shape (n, 3), got {pos.shape}")
    rad = v.finite_array("rad", rad, (pos.shape[0],))
    c = v.finite_array("centre", centre, (2,))
    sectors = v.positive_int("sectors", sectors)
    lo = v.in_range("lo", lo, 0.0, 1.0, hi_open=True)
    hi = v.in_range("hi", hi, lo, 1.0, lo_open=True)
    dx, dy = pos[:, 0] - c[0], pos[:, 1] - c[1]
    rho = np.hypot(dx, dy)
    top = pos[:, 2] + rad - floor
    width = 2.0 * float(rad.mean())
    ring = (rho / width).astype(np.int64)
    sec = ((np.arctan2(dy, dx) + math.pi) / (2.0 * math.pi) * sectors).astype(np.int64) % sectors
    nr = int(ring.max()) + 1
    surf = np.full((sectors, nr), -np.inf)
    np.maximum.at(surf, (sec, ring), top)
    r_mid = (np.arange(nr) + 0.5) * width
    angles, peaks, feet = [], [], []
    for s in range(sectors):
        h = surf[s]
        ok = np.isfinite(h)
        if not ok.any():
            raise ValueError(f"sector {s} of {sectors} holds no grain: not a heap around "
                             f"centre = {c.tolist()}")
        k0 = int(np.argmax(np.where(ok, h, -np.inf)))
        peak = float(h[k0])
        sel = ok & (np.arange(nr) >= k0) & (h >= lo * peak) & (h <= hi * peak)
        if sel.sum() < 3:
            raise ValueError(f"sector {s}: {int(sel.sum())} rings on the flank between "
                             f"lo = {lo} and hi = {hi} of the peak {peak:.4g} m; a line needs 3")
        slope, icpt = np.polyfit(r_mid[sel], h[sel], 1)
        angles.append(math.degrees(math.atan(-slope)))
        peaks.append(peak)
        feet.append(-icpt / slope if slope < 0 else math.inf)
    a = np.array(angles)
    return float(a.mean()), float(a.std()), tuple(float(x) for x in a), \
        float(np.mean(peaks)), float(np.mean(feet))


def _column(kind: GrainParams, radius, height, spacing, jitter, seed):
    """A jittered cubic lattice ``spacing`` diameters apart filling the
    cylinder of ``radius`` [m] up to ``height`` [m] (loose: it settles to a
    random packing)."""
    d = 2.0 * kind.radius
    a = spacing * d
    r_in = radius - kind.radius
    g = np.arange(-r_in, r_in + 1e-12, a)
    z = kind.radius + np.arange(0.0, height - d, a)
    X, Y, Z = np.meshgrid(g, g, z, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= r_in - 0.5 * (a - d)]
    rng = np.random.default_rng(seed)
    pts += rng.uniform(-1.0, 1.0, pts.shape) * (jitter * (a - d) / 2)
    pts[:, 2] = np.maximum(pts[:, 2], kind.radius)
    return pts


def _wall_force(ag: Agglomerate, radius, bottom, k, z, out):
    """The cylinder's push [N] on the grains above its rim ``bottom`` [m]:
    a repulsive spring-damper on each grain overlapping the wall, added to
    ``out``."""
    p, vel = ag.pos, ag.vel
    rho = np.hypot(p[:, 0], p[:, 1])
    over = rho + ag.rad - radius
    on = (over > 0.0) & (p[:, 2] > bottom) & (rho > 0.0)
    if on.any():
        nx, ny = p[on, 0] / rho[on], p[on, 1] / rho[on]
        vr = vel[on, 0] * nx + vel[on, 1] * ny
        f = np.maximum(k * over[on] + z * vr, 0.0)    # pushes inward only
        out[on, 0] -= f * nx
        out[on, 1] -= f * ny


def _plate_force(ag: Agglomerate, level, hole, k, z, out):
    """The funnel's bottom at ``level`` [m], open within ``hole`` [m] of the
    axis: a repulsive spring-damper on the grains whose centre lies over the
    plate (above ``level``, farther than ``hole`` from the axis), added to
    ``out``; a centre below ``level`` has gone through."""
    p, vel = ag.pos, ag.vel
    rho = np.hypot(p[:, 0], p[:, 1])
    over = level + ag.rad - p[:, 2]
    on = (over > 0.0) & (p[:, 2] >= level) & (rho > hole)
    if on.any():
        out[on, 2] += np.maximum(k * over[on] - z * vel[on, 2], 0.0)


def _check_dt(kind: GrainParams, dt):
    omega = math.sqrt(kind.stiffness / kind.mass)
    if not omega * dt < 0.5:
        raise ValueError(f"dt = {dt!r} s is invalid: the funnel's walls (stiffness "
                         f"{kind.stiffness:.4g} N/m on {kind.mass:.4g} kg grains) are refreshed "
                         f"once a step and need omega dt < 0.5; valid range (0, "
                         f"{0.5 / omega:.4g}) s")
    return dt


def _walls(ag, kind, dt, duration, walls, until=None, keep=False):
    """Step ``ag`` by ``dt`` for ``duration`` [s] with the wall forces
    ``walls(t, out)`` refreshed every step; stops early once ``until()``;
    the wall forces are cleared at the end unless ``keep``."""
    f = np.zeros_like(ag.pos)
    t = 0.0
    while t < duration - 1e-12:
        f[:] = 0.0
        walls(t, f)
        ag.f_ext[:] = f
        ag.step(dt)
        t += dt
        if until is not None and until():
            break
    if not keep:
        ag.f_ext[:] = 0.0
    return t


def _pile(ag, top, settle, dt):
    t = 0.0
    while t < settle - 1e-12:
        ag.step(dt)
        t += dt
    mean, spread, secs, height, foot = repose_angle(ag.pos, ag.rad)
    speed = float(np.linalg.norm(ag.vel, axis=1).max())
    return Pile(angle=mean, spread=spread, sectors=secs, height=height, foot=foot,
                grains=ag.n, column_height=top, speed=speed)


def _kind(kinds):
    kinds = (kinds,) if isinstance(kinds, GrainParams) else tuple(kinds)
    return kinds, kinds[0]


def _box(L, R, kind):
    L = v.positive("box", L, "m")
    if not L > R + 2.0 * kind.radius:
        raise ValueError(f"box = {L!r} m is invalid: the floor's half-width must exceed the "
                         f"cylinder's radius plus a grain, valid range ({R + 2 * kind.radius:.4g}"
                         f", inf)")
    return L


def lift_pile(kinds, *, column_radius: float = 0.04, column_height: float = 0.09,
              box: float = 0.12, lift_speed: float = 0.05, settle_column: float = 0.3,
              settle: float = 0.5, dt: float = 1.5e-4, spacing: float = 1.15,
              jitter: float = 0.45, stir: float = 0.3, seed: int = 0):
    """The lifted-cylinder test on grains of ``kinds`` (one
    :class:`GrainParams`, or a preset's kinds: the first is used).

    - ``column_radius`` [m]: the cylinder's inner radius;
      ``column_height`` [m]: the height of the loose lattice poured into it
      (``spacing`` diameters apart, jittered by ``jitter``, every grain
      thrown with a random velocity of ``stir`` [m/s] rms per axis, seeded
      by ``seed``: a lattice let fall as it is stays stacked in columns);
      it settles ``settle_column`` [s] to a random packing;
    - ``box`` [m]: half-width of the square floor (walls far from the heap);
    - the cylinder is lifted at ``lift_speed`` [m/s] until its rim clears the
      column, then the heap settles ``settle`` [s];
    - ``dt`` [s]: the step at which the wall's force is refreshed (the
      agglomerate substeps within it).

    Returns ``(agglomerate, Pile)``."""
    kinds, kind = _kind(kinds)
    R = v.positive("column_radius", column_radius, "m")
    Hc = v.positive("column_height", column_height, "m")
    L = _box(box, R, kind)
    vl = v.positive("lift_speed", lift_speed, "m/s")
    v.nonnegative("settle_column", settle_column, "s")
    v.nonnegative("settle", settle, "s")
    dt = _check_dt(kind, v.positive("dt", dt, "s"))
    v.nonnegative("stir", stir, "m/s")
    pts = _column(kind, R, Hc, spacing, jitter, seed)
    vel = np.random.default_rng(seed + 1).normal(0.0, stir, pts.shape)
    ag = Agglomerate(kinds, pts, lo=[-L, -L, 0.0], hi=[L, L, 2.0 * Hc], vel=vel)
    k_w, z_w = kind.stiffness, kind.damping
    _walls(ag, kind, dt, settle_column, lambda t, f: _wall_force(ag, R, -math.inf, k_w, z_w, f))
    top = float((ag.pos[:, 2] + ag.rad).max())
    _walls(ag, kind, dt, (top + 2.0 * kind.radius) / vl,
           lambda t, f: _wall_force(ag, R, vl * t, k_w, z_w, f))
    return ag, _pile(ag, top, settle, dt)


def pour_pile(kinds, *, funnel_radius: float = 0.03, fill: float = 0.075,
              orifice: float = 0.026, outlet: float = 0.06, box: float = 0.1,
              settle_column: float = 0.3, drain: float = 4.0, settle: float = 0.5,
              dt: float = 1.5e-4, spacing: float = 1.15, jitter: float = 0.45,
              stir: float = 0.3, seed: int = 0):
    """A heap poured from a funnel onto the floor (the poured angle of
    repose, as dry sand's 30-35 deg is measured), on grains of ``kinds``
    (one :class:`GrainParams`, or a preset's kinds: the first is used).

    - the funnel: a smooth vertical cylinder of radius ``funnel_radius`` [m]
      whose flat bottom lies ``outlet`` [m] over the floor, with a round
      hole ``orifice`` [m] across in its middle (at least 5 grain diameters:
      narrower ones arch and jam);
    - it is filled with a loose lattice ``fill`` [m] tall (``spacing``
      diameters apart, jittered by ``jitter``, every grain thrown with a
      random velocity of ``stir`` [m/s] rms per axis, seeded by ``seed``),
      settled ``settle_column`` [s] with the hole shut;
    - the hole opens; the grains drain onto the floor until none is left in
      the funnel (at most ``drain`` [s], else an error), then the funnel is
      taken away and the heap settles ``settle`` [s];
    - ``box`` [m]: half-width of the square floor (its walls far from the
      heap); ``dt`` [s]: the step at which the funnel's force is refreshed
      (the agglomerate substeps within it).

    Returns ``(agglomerate, Pile)``; ``Pile.column_height`` is the settled
    fill's top over the funnel's bottom."""
    kinds, kind = _kind(kinds)
    R = v.positive("funnel_radius", funnel_radius, "m")
    Hc = v.positive("fill", fill, "m")
    d = 2.0 * kind.radius
    o = v.in_range("orifice", orifice, 5.0 * d, 2.0 * R, "m")
    z0 = v.positive("outlet", outlet, "m")
    L = _box(box, R, kind)
    v.nonnegative("settle_column", settle_column, "s")
    v.positive("drain", drain, "s")
    v.nonnegative("settle", settle, "s")
    dt = _check_dt(kind, v.positive("dt", dt, "s"))
    v.nonnegative("stir", stir, "m/s")
    pts = _column(kind, R, Hc, spacing, jitter, seed)
    pts[:, 2] += z0
    vel = np.random.default_rng(seed + 1).normal(0.0, stir, pts.shape)
    ag = Agglomerate(kinds, pts, lo=[-L, -L, 0.0], hi=[L, L, z0 + 2.0 * Hc], vel=vel)
    k_w, z_w = kind.stiffness, kind.damping

    def funnel(hole):
        def walls(t, f):
            _wall_force(ag, R, z0, k_w, z_w, f)
            _plate_force(ag, z0, hole, k_w, z_w, f)
        return walls

    _walls(ag, kind, dt, settle_column, funnel(0.0))
    top = float((ag.pos[:, 2] + ag.rad).max()) - z0
    # drain until the flow stops: a flat-bottomed funnel keeps a dead zone of
    # grains at rest on its bottom around the hole, which stays in place
    # (held by the funnel, far above the heap) and is not part of the heap
    in_funnel = lambda: int(np.count_nonzero(ag.pos[:, 2] >= z0))      # noqa: E731
    last, still = [in_funnel(), 0.0]
    t, window = 0.0, 0.05
    while True:
        _walls(ag, kind, dt, window, funnel(0.5 * o), keep=True)
        t += window
        now = in_funnel()
        still = still + window if now == last else 0.0
        last = now
        if still >= 0.2 - 1e-9:
            break
        if t >= drain - 1e-9:
            raise ValueError(f"drain = {drain!r} s is too short: {now} of {ag.n} grains still "
                             f"in the funnel and flowing; valid: a longer drain")
    _walls(ag, kind, dt, settle, funnel(0.5 * o))
    heap = ag.pos[:, 2] < z0
    mean, spread, secs, height, foot = repose_angle(ag.pos[heap], ag.rad[heap])
    speed = float(np.linalg.norm(ag.vel[heap], axis=1).max())
    return ag, Pile(angle=mean, spread=spread, sectors=secs, height=height, foot=foot,
                    grains=int(heap.sum()), column_height=top, speed=speed)
