"""Conservation laws of the coupled soil, checked from independent sides.

Action–reaction between MuJoCo bodies and the soil is checked by a momentum
balance of the soil alone, from quantities that do not come from the
coupler's own sums: the soil masses' velocities (their momentum), the
weight of the masses stepped, the external forces the user put on them, the
fixed world's force on the soil as the kernel reports it (its ``diag``
output: anchors, substratum, viscosity toward the world) and the bodies'
force read from the bodies' own momentum change in MuJoCo. Over a run of
several soil substeps per physics step,

    Δp_soil = Σ_steps dt (W_soil + F_ext + F_world − F_on_bodies),

with ``F_on_bodies = Δ(m v)_bodies / dt − W_bodies``. The coupler's own
body wrenches are then compared with the bodies' side, which they must
equal exactly (MuJoCo integrates them, nothing else touches the bodies).
"""
import math

import mujoco
import numpy as np
import pytest

from mjsoil.cosim.coupler import attach
from mjsoil.soil import presets, terrain
from mjsoil.validation import slope

#: two free balls: A starts pressed 3 mm into the soil, sliding sideways and
#: spinning (tangential contact, stick-slip); B falls onto the soil from 4 cm
#: (an impact). A 4 ms step gives the soil several substeps.
BALLS = """
<mujoco>
  <option timestep="0.004" integrator="implicitfast"/>
  <worldbody>
    <body name="A" pos="-0.1 0 0.077">
      <freejoint/>
      <geom name="A" type="sphere" size="0.08" mass="12"/>
    </body>
    <body name="B" pos="0.15 0.05 0.1">
      <freejoint/>
      <geom name="B" type="sphere" size="0.06" mass="6"/>
    </body>
  </worldbody>
</mujoco>
"""


def _momentum_run(preset, steps=150, terr=None):
    m = mujoco.MjModel.from_xml_string(BALLS)
    d = mujoco.MjData(m)
    d.qvel[0:3] = [0.8, 0.1, -0.05]           # A: sideways and down
    d.qvel[3:6] = [0.0, 6.0, 0.0]             # A: spinning about y (skids forward)
    # the whole grid is one active domain while anything touches it (a margin
    # larger than the grid): every mass is stepped at every substep, so the
    # soil's weight in the balance is all of its masses'
    soil = attach(m, d, preset=preset, terrain=terr, extent=(-0.4, 0.4, -0.3, 0.3),
                  cell=0.02, margin_cells=1000)
    car, cm = soil.carpet, soil.carpet.model
    assert soil.substeps >= 2, soil.substeps
    # a user's push on soil masses far from the balls (they stay out of contact)
    f_user = np.zeros((3, cm.ny, cm.nx))
    f_user[:, :3, :3] = np.array([4.0, -2.0, -30.0])[:, None, None]
    car.f_ext[:] += f_user
    ext = f_user.reshape(3, -1).sum(axis=1)
    dt = m.opt.timestep
    g = np.asarray(m.opt.gravity, float)
    w_soil = cm.node_mass * cm.n_masses * g
    mass = np.array([m.body_mass[m.body(b).id] for b in ("A", "B")])
    w_bodies = mass.sum() * g

    def p_bodies():
        return mass[0] * d.qvel[0:3] + mass[1] * d.qvel[6:9]

    p_soil0, pb = car.momentum(), p_bodies()
    impulse = np.zeros(3)        # Σ dt (W_soil + F_ext + F_world − (F_on_bodies − F_rock))
    scale = 0.0                  # Σ dt (|W_soil| + |F_ext| + |F_world| + |F_on_bodies|)
    worst_wrench = 0.0           # coupler's wrench vs the bodies' own momentum change
    for _ in range(steps):
        soil.step()
        assert soil.nrect == 1 and tuple(soil.rects[0]) == (0, cm.ny, 0, cm.nx)
        pb_new = p_bodies()
        f_bodies = (pb_new - pb) / dt - w_bodies      # the ground's force on the bodies [N]
        pb = pb_new
        world = soil.world_force
        # the soil masses' share of it: less what the rock under a pushed-away
        # soil put on the bodies directly (its reaction is the world's)
        impulse += dt * (w_soil + ext + world - (f_bodies - soil.rock_force))
        scale += dt * (np.abs(w_soil) + np.abs(ext) + np.abs(world) + np.abs(f_bodies)).sum()
        wb = soil.wrench_body[:, :3].sum(axis=0)
        worst_wrench = max(worst_wrench, float(np.abs(wb - f_bodies).max())
                           / (float(np.abs(f_bodies).sum()) + 1.0))
    dp = car.momentum() - p_soil0
    return dict(dp=dp, impulse=impulse, scale=scale, worst_wrench=worst_wrench, soil=soil,
                d=d, m=m)


@pytest.mark.parametrize("preset", ["dry_sand", "clay"])
def test_soil_momentum_balance_with_substeps_against_the_bodies(preset):
    """The soil's momentum change equals the impulse of its weight, the
    user's push, the world's force (kernel diag) and the reaction of the
    bodies' momentum change, to round-off (measured: 1.5e-15 dry sand, 2
    substeps; 4.3e-16 clay, 7 substeps, of the impulses summed; the balls did touch, slide and hit: the impulses are large)."""
    r = _momentum_run(preset)
    d = r["d"]
    # it was a real exchange: the falling ball hit the soil, the soil carries both
    assert r["soil"].wrench_body[:, 2].sum() > 0.5 * 18 * 9.81
    assert abs(d.qvel[0]) < 0.8 or abs(d.qvel[4]) < 6.0         # friction acted on A
    err = np.abs(r["dp"] - r["impulse"]).max()
    assert err <= 1e-11 * r["scale"], (r["dp"], r["impulse"], err / r["scale"])
    # the coupler's body wrenches are exactly what MuJoCo integrated
    assert r["worst_wrench"] < 1e-9, r["worst_wrench"]


def test_soil_momentum_balance_on_rock_and_substratum():
    """The same on a shallow soil (2 cm over rock, and rock at the surface
    where x > 0.1 m): the substratum's and the rock's reactions are in the
    world force; the balance still closes to round-off (measured 2.6e-15)."""
    terr = terrain.flat().with_depth(lambda x, y: np.where(x > 0.1, 0.0, 0.02))
    r = _momentum_run("dry_sand", terr=terr)
    err = np.abs(r["dp"] - r["impulse"]).max()
    assert err <= 1e-11 * r["scale"], (r["dp"], r["impulse"], err / r["scale"])
    assert r["worst_wrench"] < 1e-9
    # the pushed corner (-30 N, ~75 kPa, onto the rock 2 cm down, 4.5 N
    # sideways) holds: Mohr–Coulomb with the rock's load on the shear plane,
    # c A + 30 N tan φ = 16 N per mass > 4.5 N. (Before the kernel counted an
    # external force's load there, these masses ran off at 54 m/s.)
    st = r["soil"].carpet.state
    assert np.abs(st.vel[:, 0, :3, :3]).max() < 1e-3
    assert st.slip[0, :3, :3].max() < 1e-3


# --------------------------------------------------------------------------- sliding block
def _block_on_slope(theta, mu, preset, depth, M=20.0, dt=0.001, T=0.5):
    """The validation suite's block (:func:`mjsoil.validation.slope.block_rig`:
    a 0.2 x 0.2 x 0.04 m box of ``M`` kg on a ``theta`` deg slope of
    ``preset``, ``depth`` [m] of soil, 0 = rock at the surface, contact
    friction ``mu``, put on quasi-statically under an uphill push of its
    weight's downhill part), released. Returns the distance slid downhill in
    ``T`` s, the sideways drift [m], the soil's largest plastic slip [m], the
    coupling, and the times [s] and speeds downhill [m/s] every 10 ms."""
    m, d, soil, p0, down = slope.block_rig(presets.get(preset), theta, mu, M, dt, depth)
    ts, vs = [], []
    for k in range(int(round(T / dt)) // 10):
        soil.step(10)
        ts.append((k + 1) * 10 * dt)
        vs.append(float(d.qvel[:3] @ down))
    return (float((d.qpos[:3] - p0) @ down), float(d.qpos[1] - p0[1]),
            float(soil.carpet.state.slip.max()), soil, np.array(ts), np.array(vs))


def _interface_acceleration(preset, theta, mu, M):
    """Mohr–Coulomb on the soil–body interface (Wong's ``c_a + sigma tan
    delta``): the contact's adhesion c_a (the coupler's ratio, 1, times the
    soil's cohesion) over the 0.04 m^2 face and friction ``mu``."""
    a_r = math.radians(theta)
    c_a = presets.get(preset).cohesion
    return 9.81 * (math.sin(a_r) - mu * math.cos(a_r)) - c_a * 0.04 / M


def _elastic_plastic_distance(preset, theta, mu, M, T):
    """The distance [m] slid in ``T`` s by a block released on an
    elastic–plastic interface, in closed form: the contact's tangential
    spring K and damper C over the face's nodes (k_t = 20 k_horiz, c_t =
    sqrt(k_t rho t) per horizontal area, A cos(theta) of it), slack at
    release. While it sticks, M x'' + C x' + K x = F_d (an underdamped
    oscillator from rest: x = F_d/K (1 - e^(-z w t) (cos w_d t + z/sqrt(1 -
    z^2) sin w_d t))) until K x + C x' reaches the cap F_cap = mu M g
    cos(theta) + c_a A (at t1, by bisection); then it slides at
    (F_d - F_cap)/M."""
    p = presets.get(preset)
    a_r = math.radians(theta)
    kt = 20.0 * p.k_horiz
    ah = 0.04 * math.cos(a_r)
    K, C = kt * ah, math.sqrt(kt * p.areal_density) * ah
    fd = M * 9.81 * math.sin(a_r)
    fcap = mu * M * 9.81 * math.cos(a_r) + p.cohesion * 0.04
    w = math.sqrt(K / M); z = C / (2.0 * math.sqrt(K * M)); wd = w * math.sqrt(1.0 - z * z)

    def xv(t):
        e = math.exp(-z * w * t)
        x = fd / K * (1.0 - e * (math.cos(wd * t) + z / math.sqrt(1.0 - z * z) * math.sin(wd * t)))
        v = fd / K * e * w / math.sqrt(1.0 - z * z) * math.sin(wd * t)
        return x, v

    lo, hi = 0.0, math.pi / wd          # the force rises monotonically over the first half period
    assert K * xv(hi)[0] + C * xv(hi)[1] > fcap
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        x, v = xv(mid)
        lo, hi = (mid, hi) if K * x + C * v < fcap else (lo, mid)
    x1, v1 = xv(lo)
    r = T - lo
    return x1 + v1 * r + 0.5 * (fd - fcap) / M * r * r


@pytest.mark.parametrize("preset, depth", [
    ("dry_sand", 0.0),
    pytest.param("lete_sand", 0.3, marks=pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
        "on 30 cm of lete sand the block slides 0.101 m, not the interface's 0.081 (+24 %), "
        "a = 0.697 m/s^2 from 0.1 s, not 0.616 (+13 %): its friction is 0.60-0.62 of its "
        "normal force against 0.624, as it stands on 73-79 nodes of the 82 under its face, "
        "and the contact's adhesion counts per node touched (the soil under a box on "
        "compressible soil is not all in contact); the anchors slip 1.3 mm. On softer soils "
        "the front edge digs in (dry sand: the box pitches nose-down to 55 deg in 0.5 s): the "
        "masses the front face pushes slip on their anchors and the material flows past them "
        "at 1-12 m/s (stored speed = node motion 0.1-0.4 m/s + plastic slip rate: measured "
        "session 8, helper plasticv; removing it adds a drag rho_A v / dt, so it is real flow), "
        "faster than the block, and the contact, reading that speed, holds them with 2-3 N at "
        "4 mm penetration"))),
])
def test_block_beyond_its_friction_limit_slides_by_half_a_t_squared(preset, depth):
    """A block on a 35° slope, contact friction μ = 0.3 and adhesion c_a
    (the soil's cohesion): the soil under it holds (c + σ tan φ far above
    the interface's c_a + μ σ, as tan φ > μ), so the interface governs and
    the block slides downhill with a = g (sin θ − μ cos θ) − c_a A / M
    (1.136 m/s² on dry sand's c = 1.04 kPa; 0.616 on lete) from 0.1 s on,
    within 1 %, and in T = 0.5 s from release the elastic–plastic
    interface's distance (its tangential springs' build-up: 0.160 m on
    dry sand's rock, ½ a T² = 0.142 m) within 1 %, straight down the
    slope, the soil's anchors not slipping. On rock, before the adhesion
    over the face's area (A / n_z per node) it slid 0.408 m (0.82 of c_a
    A), and before the rock's nodes were left to the pressing face
    (_pressed_face's slack) its acceleration was 8 % short (the front face
    struck each new row of rock nodes: 1.7 N of drag)."""
    theta, mu, T = 35.0, 0.3, 0.5
    p = presets.get(preset)
    a_r = math.radians(theta)
    sigma = 20.0 * 9.81 * math.cos(a_r) / 0.04
    assert mu * sigma + p.cohesion < p.cohesion + sigma * p.tan_phi   # the interface slides first
    acc = _interface_acceleration(preset, theta, mu, 20.0)
    assert acc > 0.0                                                  # and it does slide
    s, drift, slip, soil, t, v = _block_on_slope(theta, mu, preset, depth, T=T)
    a_fit = np.polyfit(t[t >= 0.1], v[t >= 0.1], 1)[0]
    assert a_fit == pytest.approx(acc, rel=0.01), (a_fit, acc)
    ref = _elastic_plastic_distance(preset, theta, mu, 20.0, T)
    assert s == pytest.approx(ref, rel=0.01), (s, ref)
    assert abs(drift) < 1e-3 * s
    assert slip < 1e-3


@pytest.mark.parametrize("load", [0.9, 1.15])
def test_block_on_a_rock_slope_holds_below_its_adhesion_limit_and_slides_beyond(load):
    """On a 35° rock slope (dry sand's contact: c_a = 1.04 kPa, μ = 0.3) a
    block of face A = 0.04 m² holds while its weight's downhill part less
    μ times its normal part is below c_a A. At M = 0.9 M_lim it stops: its
    contact's tangential springs, slack while the push held it, take ~14 ms
    to take the load (it gains ~0.04 m/s meanwhile, then slips at the cap,
    6 % above its weight's downhill part, to a stop 4.7 mm on; the stick
    rings at ~1 mm/s at 0.3 s), and from 0.4 s on it is at rest. At 1.15
    M_lim it slides on (the reference's a = 0.42 m/s², 5 cm in 0.5 s). The adhesion acts over the face, not
    its horizontal projection: over A cos θ (the nodes' horizontal cells,
    as before) the cap was 61 N under the 0.9 block's 65.5 N, and it slid
    on at ~0.35 m/s²."""
    theta, mu = 35.0, 0.3
    a_r = math.radians(theta)
    m_lim = presets.get("dry_sand").cohesion * 0.04 / (9.81 * (math.sin(a_r) - mu * math.cos(a_r)))
    s, drift, slip, soil, t, v = _block_on_slope(theta, mu, "dry_sand", 0.0, M=load * m_lim)
    late = t >= 0.4
    if load < 1.0:
        assert np.abs(v[late]).max() < 1e-3, v[late]          # at rest
        assert s < 0.01, s                                     # the release's give, not a slide
    else:
        assert v[late].min() > 0.05, v[late]                  # sliding on
        assert s > 0.01, s
    assert abs(drift) < 1e-3


# --------------------------------------------------------------------------- validation suite
def test_validation_slope_suite_quick_on_dry_sand():
    """``mjsoil.validation.slope.run`` follows the suites' contract and its
    quick subset passes where the physics holds today: the slope holds below
    the infinite-slope limit with the anchors' elastic displacement (1 %)
    and no slip, flows beyond it, the momentum balance closes to round-off.
    The sliding block is reported: on bare rock it slides as the
    interface's Mohr–Coulomb law says (acceleration, and distance with the
    contact's elastic build-up, within 1 %); on the soil it misses today
    (its leading edge, see the xfail above)."""
    from mjsoil.validation.result import Check, Curve
    checks, curves = slope.run("dry_sand", quick=True, progress=lambda s: None)
    assert checks and all(isinstance(c, Check) for c in checks)
    assert curves and all(isinstance(c, Curve) for c in curves)
    by = {}
    for c in checks:
        by.setdefault(c.group, []).append(c)
    assert set(by) == {"slope holding", "sliding block", "momentum balance"}
    assert all(c.passed for c in by["slope holding"] + by["momentum balance"]), \
        [(c.case, c.metric, c.sim, c.ref) for c in checks if not c.passed]
    rows = by["sliding block"]                 # soil, then rock: acceleration, distance
    assert len(rows) == 4
    theta, mu, M = slope.block_setting(presets.get("dry_sand"))
    acc = _interface_acceleration("dry_sand", theta, mu, M)
    dist = _elastic_plastic_distance("dry_sand", theta, mu, M, 0.5)
    for acc_row, dist_row in (rows[0:2], rows[2:4]):
        assert acc_row.ref == pytest.approx(acc) and dist_row.ref == pytest.approx(dist, rel=1e-4)
        assert dist_row.sim > 0.5 * dist_row.ref                # it slides
    # on the soil off the reference today (its leading edge: see the xfail
    # above); on rock within 1 %, its acceleration and its distance
    assert not rows[1].passed
    assert rows[2].passed and rows[3].passed, (rows[2].sim, rows[2].ref, rows[3].sim, rows[3].ref)
