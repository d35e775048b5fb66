"""Granular behaviour one can check against a formula or a measured range
(issue #13 item 3): a cohesive column that stands under its own weight and
one that collapses past the height its bonds can carry; the cohesionless
sand's heap at dry sand's angle of repose (30-35 deg); a ball dropped into
that sand against the granular impact law of Uehara et al. (2003)."""
import math

import numpy as np
import pytest

from mjsoil.grains import Agglomerate, GrainParams, pile, presets
from mjsoil.grains.params import REPOSE_TABLE, repose_friction

# --- the cohesive column ----------------------------------------------------------
#
# A 2D column of grains in hexagonal rows, alternately m and m-1 grains wide,
# on the frictionless-at-rest floor (the agglomerates' tangential law is
# viscous: no static friction). Under its own weight the diagonal contacts
# (+-60 deg) carry the load: a grain of the second row carrying V [N] pushes
# on the two grains under it with C = V/sqrt(3) each, whose horizontal part
# C/2 spreads the bottom row; with no floor friction only the bottom row's
# horizontal bonds hold it, in tension T = V / (2 sqrt(3)) (as in a continuum
# column, sigma_xx = 0: the 0-deg bonds carry half the diagonals' compression).
# The one-minimum bond carries at most its well depth f_c = c d^2 (Rumpf,
# GrainParams.from_material), so the column collapses once
#     V = W_above / (m - 1) > 2 sqrt(3) f_c,
# W_above the weight of all grains above the bottom row. V = W/(m-1) takes
# the load as shared evenly by the m-1 grains of the second row (the edge
# grains of the wider rows hang on their neighbours): an approximation, so the
# bracket checked is [0.85, 1.2] of the threshold, not a sharp line.
#
# Cohesion: the agglomerates' law (one-minimum profile, presets.RADIUS,
# presets.DENSITY, 30 deg) with c = 300 Pa instead of the presets' 2000 Pa:
# with 2000 Pa the threshold is 117 rows (0.41 m) and a 6-grain-wide column
# fails before that by bending (measured: a 94-row column, 0.8 of it, falls),
# a different failure than the one the formula describes.

COHESION = 300.0      # [Pa]
WIDTH = 6             # grains in the wide rows


def _kind():
    return GrainParams.from_material(presets.RADIUS, presets.DENSITY, COHESION, 30.0)


def _column(kind, rows):
    d = 2.0 * kind.radius
    pts = []
    for k in range(rows):
        w = WIDTH if k % 2 == 0 else WIDTH - 1
        for i in range(w):
            pts.append([(i - (w - 1) / 2) * d, kind.radius + k * d * math.sqrt(3) / 2])
    return np.array(pts)


def _load_ratio(kind, rows):
    """V / (2 sqrt(3) f_c): the bottom bonds' tension over what they carry."""
    n = len(_column(kind, rows))
    w_above = (n - WIDTH) * kind.mass * 9.81
    return w_above / (WIDTH - 1) / (2.0 * math.sqrt(3) * kind.cohesion_force)


def _stand(kind, rows, ramp=0.4, hold=0.4, dt=1e-3):
    """The column under gravity brought in over ``ramp`` s (quasi-static:
    no dynamic overshoot of the bonds), then held: (top / initial top,
    width / initial width, max grain speed [m/s])."""
    pos = _column(kind, rows)
    ag = Agglomerate(kind, pos, lo=[-0.5, 0.0], hi=[0.5, 0.5], gravity=0.0)
    t = 0.0
    while t < ramp + hold - 1e-9:
        ag.gravity = 9.81 * min(1.0, (t + dt) / ramp)
        ag.step(dt)
        t += dt
    width = lambda p: p[:, 0].max() - p[:, 0].min()       # noqa: E731
    return (ag.pos[:, 1].max() / pos[:, 1].max(), width(ag.pos) / width(pos),
            float(np.abs(ag.vel).max()))


def test_cohesive_column_stands_below_and_collapses_above_its_threshold():
    kind = _kind()
    ratios = {r: _load_ratio(kind, r) for r in range(3, 60)}
    below = max(r for r, x in ratios.items() if x <= 0.85)
    above = min(r for r, x in ratios.items() if x >= 1.2)
    top, width, vmax = _stand(kind, below)
    # it stands: squeezed by its contacts' overlap only, still, as wide as built
    assert top > 0.99 and abs(width - 1.0) < 0.01 and vmax < 1e-4, (below, top, width, vmax)
    top, width, vmax = _stand(kind, above)
    # it collapses: the bottom row spreads and the column slumps
    assert top < 0.8 and width > 1.3, (above, top, width, vmax)


# --- a ball dropped into the sand ---------------------------------------------------
#
# Uehara, Ambroso, Ojha, Durian, PRL 90, 194301 (2003): a ball of diameter D
# and density rho_b dropped from rest into a cohesionless granular bed of
# bulk density rho_g stops at the depth
#     d = 0.14 / mu * (rho_b / rho_g)^(1/2) * D^(2/3) * H^(1/3),
# H = h + d the total drop distance, mu = tan(angle of repose). Measured
# here: a steel ball (7800 kg/m^3, D = 24 mm, 6 grain diameters) let go
# 3 mm over the highest grain under it with the speed of a fall from h
# (H counts from the mean surface), on a poured 'sand' bed (see ball_drop)
# 8 cm x 8 cm, about 2.9 cm deep (solid fraction 0.56); d, below the mean
# surface, at 0.12 s after release; mu = tan of the angle of repose measured on
# the heap above. Why the depth goes as H^0.4-0.6 and not H^(1/3) (measured, see
# the xfail's reason): these grains are soft for an impact (a contact lasts
# 0.84 ms, 0.09-0.29 of the time the ball takes to cross a grain), so the bed
# stops the ball as a linear spring would; stiffer grains jam this small,
# few-grains-per-ball bed instead. Not the walls, floor or speed range.

BALL_R = 0.012
RHO_B = 7800.0
HEIGHTS = (0.01, 0.025, 0.05, 0.1)


def ball_drop(heights=HEIGHTS, *, width=0.08, fill=0.07, seed=0, kinds=None, contact=None,
              spacing=1.4, jitter=0.55, stir=0.5):
    """Penetration [m] of the ball for each drop height [m]: a list of
    (h, H, d, final speed / impact speed, fastest grain [m/s]), and the bed
    (solid fraction, surface height, grains, bulk density). The bed is
    poured: a jittered lattice ``spacing`` diameters apart, every grain
    thrown with a random velocity of ``stir`` [m/s] rms per axis (seeded),
    settled 0.3 s: a random loose packing, not the lattice's order."""
    import mujoco
    from mjsoil.cosim.grain_coupler import GrainCoupling
    if kinds is None:
        kinds, _ = presets.get("sand")
    ag = Agglomerate.bed(kinds, dims=3, extent=(-width / 2, width / 2) * 2, depth=fill,
                         spacing=spacing, jitter=jitter, seed=seed)
    ag.vel[:] = np.random.default_rng(seed + 1).normal(0.0, stir, ag.vel.shape)
    ag.settle(0.3)
    g = np.linspace(-width / 4, width / 4, 21)
    X, Y = np.meshgrid(g, g)
    surf = float(ag.height(X.ravel(), Y.ravel()).mean())
    phi = float(ag.mass.sum() / kinds[0].density / (width * width * surf))
    mass = RHO_B * 4.0 / 3.0 * math.pi * BALL_R ** 3
    dt = 0.95 * ag.stable_dt(extra_stiffness=kinds[0].stiffness)
    xml = f"""<mujoco><option timestep="{dt:.6g}" gravity="0 0 -9.81"/><worldbody>
      <body name="ball" pos="0 0 0.1"><freejoint/>
      <geom name="ball" type="sphere" size="{BALL_R}" mass="{mass}"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    cp = GrainCoupling(m, d, ag, **(contact or {}))
    out = []
    gap = 0.003
    for h in heights:
        ag.reset()
        cp.reset()
        mujoco.mj_resetData(m, d)
        v0 = math.sqrt(2.0 * 9.81 * h)
        # let go just clear of the highest grain under the ball
        rho2 = (ag.pos[:, 0] ** 2 + ag.pos[:, 1] ** 2)
        reach = (BALL_R + ag.rad) ** 2
        under = rho2 < reach
        z0 = float((ag.pos[under, 2] + np.sqrt(reach[under] - rho2[under])).max()) + gap
        d.qpos[:3] = [0.0, 0.0, z0]
        d.qvel[2] = -v0
        cp.step(int(round(0.12 / m.opt.timestep)))
        pen = surf - (d.qpos[2] - BALL_R)
        out.append((h, h + (z0 - BALL_R - surf) + pen, pen,
                    float(np.linalg.norm(d.qvel[:3])) / v0, float(np.abs(ag.vel).max())))
    return out, dict(solid_fraction=phi, surface=surf, grains=ag.n, rho_g=phi * kinds[0].density)


def uehara_depth(H, mu, rho_g, D=2 * BALL_R, rho_b=RHO_B):
    return 0.14 / mu * math.sqrt(rho_b / rho_g) * D ** (2.0 / 3.0) * H ** (1.0 / 3.0)


# --- the sand's heap: dry sand's angle of repose ----------------------------------
#
# The lifted-cylinder test (mjsoil.grains.pile.lift_pile): about 4000 'sand'
# grains settled in a cylinder of radius 4 cm, the cylinder lifted at 0.05 m/s,
# the heap settled 0.5 s; the angle fitted to the flanks between 0.2 and 0.8
# of the heap's height in 8 sectors. Dry sand stands at 30-35 deg (Terzaghi,
# Peck & Mesri; the friction angle of loose dry sand). The preset's contact
# friction comes from the measured REPOSE_TABLE, so this checks the table at
# the preset's point on a fresh pour, and the heap's grains at rest.

_PILE = {}


def _sand_pile():
    if not _PILE:
        kinds, _ = presets.get("sand")
        _PILE["ag"], _PILE["pile"] = pile.lift_pile(kinds)
    return _PILE["ag"], _PILE["pile"]


@pytest.mark.slow
def test_sand_heap_stands_at_dry_sands_angle_of_repose():
    ag, p = _sand_pile()
    assert 30.0 <= p.angle <= 35.0, p
    # a cone, not a lopsided slump: every sector within 4 deg of the mean
    assert max(abs(a - p.angle) for a in p.sectors) < 4.0, p
    # the column did slump (the heap's top well below the settled column's)
    # and its foot stays clear of the box's walls
    assert p.height < 0.8 * p.column_height and p.foot < ag.hi[0] - 0.01, p
    # the soil at rest: no grain moving (speed << sqrt(g d) = 0.2 m/s), all on
    # or above the floor, none at the walls
    assert p.speed < 1e-4, p
    assert np.all(ag.pos[:, 2] > 0.9 * ag.rad)
    assert np.all(np.abs(ag.pos[:, :2]) < ag.hi[:2] - ag.rad[:, None] - 0.004)


def test_repose_angle_fits_a_cone_exactly():
    """Grains whose tops lie on an exact cone of angle a (and more grains
    inside it): the fitted flank angle is a's (random positions, 2 mm
    grains; the highest top per ring samples the surface at the ring's inner
    edge, an offset that leaves the slope exact up to the sampling gap)."""
    rng = np.random.default_rng(3)
    r = 0.002
    for a in (25.0, 33.0, 45.0):
        t = math.tan(math.radians(a))
        top, foot = 0.06, 0.06 / t
        n = 40000
        rho = foot * np.sqrt(rng.uniform(0.0, 1.0, n))
        th = rng.uniform(0.0, 2 * math.pi, n)
        z_top = top - rho * t
        ok = z_top > 2 * r
        inside = rng.uniform(0.0, 1.0, n) < 0.5           # half of them under the surface
        z = np.where(inside, r + rng.uniform(0.0, 1.0, n) * np.maximum(z_top - 2 * r, 0.0),
                     z_top - r)
        pos = np.stack([rho * np.cos(th), rho * np.sin(th), z], axis=1)[ok]
        mean, spread, secs, height, foot_fit = pile.repose_angle(pos, np.full(len(pos), r))
        assert abs(mean - a) < 0.3 and spread < 0.5, (a, mean, spread)
        assert abs(foot_fit - foot) < 2 * r, (foot, foot_fit)


def test_repose_friction_is_the_measured_table():
    mus = np.array([m for m, _ in REPOSE_TABLE])
    angles = np.array([x for _, x in REPOSE_TABLE])
    assert np.all(np.diff(mus) > 0) and np.all(np.diff(angles) > 0)
    for m, x in REPOSE_TABLE:
        assert repose_friction(x) == pytest.approx(m, rel=1e-12)
    sand = presets.get("sand")[0][0]
    assert sand.friction == pytest.approx(np.interp(presets.SAND_REPOSE, angles, mus))
    # far below tan(32 deg): grains that cannot roll need less contact friction
    assert sand.friction < 0.6 * math.tan(math.radians(presets.SAND_REPOSE))
    assert GrainParams.from_material(0.002, 2650.0, 0.0, 32.0).friction == \
        pytest.approx(math.tan(math.radians(32.0)))
    with pytest.raises(ValueError, match="friction_angle = 50"):
        GrainParams.from_material(0.002, 2650.0, 0.0, 50.0, friction="repose")
    with pytest.raises(ValueError, match="unknown friction"):
        GrainParams.from_material(0.002, 2650.0, 0.0, 32.0, friction="rolling")
    kinds, _ = presets.get("sand")
    with pytest.raises(ValueError, match="lift_speed"):
        pile.lift_pile(kinds, lift_speed=0.0)
    with pytest.raises(ValueError, match="dt = 0.001"):
        pile.lift_pile(kinds, dt=1e-3)
    with pytest.raises(ValueError, match="box"):
        pile.lift_pile(kinds, box=0.03)
    with pytest.raises(ValueError, match="orifice"):
        pile.pour_pile(kinds, orifice=0.01)
    with pytest.raises(ValueError, match="pos must"):
        pile.repose_angle(np.zeros((4, 2)), np.ones(4))


def _repose():
    """The sand's angle of repose [deg], measured by the pile above."""
    return _sand_pile()[1].angle


_DROPS = {}


def _drops():
    if not _DROPS:
        _DROPS["rows"], _DROPS["bed"] = ball_drop()
    return _DROPS["rows"], _DROPS["bed"]


@pytest.mark.slow
def test_ball_drop_stops_in_the_sand_at_the_impact_laws_depth():
    rows, bed = _drops()
    h, H, pen, slow, vgrain = (np.array(c) for c in zip(*rows))
    assert np.all(np.diff(pen) > 0)                       # deeper from higher
    assert np.all(pen < bed["surface"] - BALL_R)          # the floor is not reached
    assert np.all(slow < 0.1) and np.all(vgrain < 1.0)    # ball and grains come to rest
    mu = math.tan(math.radians(_repose()))
    ratio = pen / np.array([uehara_depth(x, mu, bed["rho_g"])
                            for x in H])
    # the depth: the same order as the law's (soft grains, a ball 6 grains wide)
    assert np.all((ratio > 0.5) & (ratio < 2.5)), ratio


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "measured on the calibrated sand (mu 0.2995, heap at 31.6 deg): d ~ H^0.50 on this pour, "
    "0.39 and 0.46 on seeds 1 and 2 (mean 0.45: seed 1 alone is inside 1/3 +- 0.1, the mean "
    "is not); 0.58 on the old mu = tan 32 sand. Not Uehara's H^(1/3) within 0.1: the soft "
    "grains stop the ball like a linear spring "
    "(d = (2 m g H / kappa)^(1/2), kappa 470-550 N/m), with little of the rigid grains' v^2 "
    "drag; 10x stiffer grains (max_overlap 0.001, their own time step) give 0.55, 0.56, 0.39 "
    "on seeds 0-2 (mean 0.50), no nearer 1/3; a ball 9 or 12 grains wide gave 0.45 and 0.41 "
    "on the old sand (docs/agglomerates.md, 'With the calibrated sand')"))
def test_ball_drop_depth_scales_as_ueharas_cube_root():
    rows, _ = _drops()
    H = np.array([r[1] for r in rows])
    pen = np.array([r[2] for r in rows])
    beta = np.polyfit(np.log(H), np.log(pen), 1)[0]
    assert abs(beta - 1.0 / 3.0) < 0.1, beta
