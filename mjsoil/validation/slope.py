"""Validation suite ``slope``: slopes that hold, blocks that slide, momentum.

- **slope holding** (the carpet under a uniform load ``p`` on a slope of
  angle θ): below the infinite-slope limit ``tan θ = tan φ + c/σ``
  (``σ = (ρ t g + p) cos θ``) the soil holds, with the tangential anchors
  carrying the downhill load elastically: displacement ``(ρ t g + p) sin θ /
  k_horiz`` along the slope, no plastic slip; beyond it the soil flows;
- **sliding block** (a box, 0.2 x 0.2 x 0.04 m, on the soil of a slope
  through :func:`mjsoil.attach`, put on quasi-statically, held by an uphill
  push, released): it slides on the soil–body interface, whose strength is
  Mohr–Coulomb's ``c_a + mu sigma`` (the contact's adhesion ``c_a``,
  ``CONTACT_ADHESION_RATIO`` times the soil's cohesion, and its friction
  ``mu``), with ``a = g (sin θ − μ cos θ) − c_a A / M``: its acceleration
  (fitted past the release's elastic build-up) within 1 %, and its distance
  in T within 1 % of the elastic–plastic interface's (:func:`block_distance`:
  the contact's soft tangential spring gives it a head start on ``½ a T²``).
  Slope, ``mu`` and mass per soil (:func:`block_setting`): beyond the
  block's limit, below the soil's own. The reference is exact on rock; on
  compressible soil the leading edge also compacts and ploughs fresh soil
  and the soil under the block shears elastically with it (both outside
  this reference; see docs/validation.md);
- **momentum balance** (two balls sliding on and falling onto the soil,
  several substeps per physics step): the soil's momentum change equals the
  impulse of its weight, a user's push on it, the world's force (the
  kernel's ``diag``) and the bodies' reaction, read from the bodies' own
  momentum in MuJoCo, to round-off.

``run(preset, quick=False, progress=None) -> (checks, curves)``
(:mod:`mjsoil.validation`); ``quick``: one holding angle, about a minute.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from ..cosim.coupler import CONTACT_ADHESION_RATIO, TANGENT_STIFFNESS_RATIO, attach
from ..soil import presets as _presets
from ..soil import terrain as _terrain
from ..soil.carpet import Carpet, SoilDivergenceError
from .result import Check, Curve

#: uniform load on the slope's carpet [Pa]
SLOPE_PRESSURE = 5.0e3
#: the sliding block: slope [deg], contact friction, mass [kg], time [s]
BLOCK_THETA, BLOCK_MU, BLOCK_MASS, BLOCK_TIME = 35.0, 0.3, 20.0, 0.5
BLOCK_DT = 0.001
#: [m^2] the block's face on the soil (0.2 x 0.2 m)
BLOCK_AREA = 0.04
#: [s] the block's support taken away over BLOCK_RAMP, then BLOCK_SETTLE at rest
BLOCK_RAMP, BLOCK_SETTLE = 1.5, 0.3
#: [s] after release, the block's speed is fitted from here on (slide_acceleration)
BLOCK_SETTLE_SLIDE = 0.1
#: relative tolerance of the block's distance (the reference is exact on rock)
BLOCK_TOL = 0.01
#: momentum residual allowed, relative to the impulses summed (round-off)
MOMENTUM_TOL = 1e-11


def _limit_angle(p, pressure):
    """Infinite-slope limit [deg]: tan θ = tan φ + c / ((ρ t g + p) cos θ)."""
    load = p.areal_density * 9.81 + pressure
    lo, hi = 0.0, 89.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        th = math.radians(mid)
        if math.tan(th) < p.tan_phi + p.cohesion / (load * math.cos(th)):
            lo = mid
        else:
            hi = mid
    return lo


def _carpet_on_slope(p, angle, pressure=SLOPE_PRESSURE, ramp=0.5, hold=1.0):
    """The carpet on a slope, its load put on quasi-statically (over ``ramp``
    s; at once, the compaction it starts leaves a loose soil without its
    frictional strength for a moment, and low-cohesion soils slip) and held
    ``hold`` s. Returns the downhill displacement of the surface masses [m]
    (mean), their largest plastic slip [m] and its growth over the last
    half of the hold [m]."""
    soil = Carpet(p, _terrain.slope(angle), extent=(0.0, 0.18, 0.0, 0.18), cell=0.02)
    m = soil.model
    th = math.radians(angle)
    up = np.array([math.cos(th), 0.0, math.sin(th)])
    nr, nh = int(round(ramp / 0.05)), int(round(hold / 0.05))
    slip_half = 0.0
    for k in range(nr + nh):
        soil.f_ext[2] = -pressure * m.cell_area * min(1.0, (k + 1) / nr)
        soil.step(0.05)
        if k == nr + nh // 2 - 1:
            slip_half = float(soil.state.slip.max())
    along = np.tensordot(up, soil.state.u[:, -1], 1)
    slip = float(soil.state.slip.max())
    return float(-along.mean()), slip, slip - slip_half


def _slope_checks(name, p, quick):
    checks, xs, ys, xr, yr = [], [], [], [], []
    lim = _limit_angle(p, SLOPE_PRESSURE)
    load = p.areal_density * 9.81 + SLOPE_PRESSURE
    fractions = (0.6,) if quick else (0.3, 0.6, 0.8)   # (at 0.9 the ramp slips lunar 0.1 mm)
    for f in fractions:
        ang = min(f * lim, 75.0)         # (terrain slopes stop short of 80 deg)
        down, slip, _ = _carpet_on_slope(p, ang)
        ref = load * math.sin(math.radians(ang)) / p.k_horiz
        checks.append(Check("slope holding", f"{ang:.1f} deg ({ang / lim:.0%} of the {lim:.1f} deg limit), "
                            f"{SLOPE_PRESSURE / 1e3:.0f} kPa, cell 2 cm", name,
                            "downhill displacement [mm]", down * 1e3, ref * 1e3, 0.01,
                            reference="elastic anchors: (rho t g + p) sin(theta) / k_horiz"))
        checks.append(Check("slope holding", f"{ang:.1f} deg", name, "plastic slip [mm]",
                            slip * 1e3, 0.0, 1e-3, rel=False,
                            reference="Mohr-Coulomb: below the infinite-slope limit"))
        xs.append(ang); ys.append(down * 1e3)
    for ang in np.linspace(0.0, lim, 20):
        xr.append(float(ang))
        yr.append(load * math.sin(math.radians(ang)) / p.k_horiz * 1e3)
    if lim < 75.0:
        ang = min(lim + 8.0, 79.0)
        _, slip, grow = _carpet_on_slope(p, ang)
        checks.append(Check("slope holding", f"{ang:.1f} deg (beyond the {lim:.1f} deg limit)",
                            name, "flows (slip still growing) [1 = yes]",
                            1.0 if grow > 1e-3 else 0.0, 1.0, 0.0, rel=False,
                            reference="Mohr-Coulomb: beyond the infinite-slope limit"))
    curve = Curve(f"slope_{name}", f"{name}: slope holding under {SLOPE_PRESSURE / 1e3:.0f} kPa",
                  "slope [deg]", "downhill displacement [mm]", "carpet", tuple(xs), tuple(ys),
                  tuple(xr), tuple(yr), "elastic anchors (to the limit)")
    return checks, [curve]


def block_acceleration(p, theta=BLOCK_THETA, mu=BLOCK_MU, mass=BLOCK_MASS):
    """The block's acceleration down the slope [m/s^2] once it slides on an
    interface of Mohr–Coulomb's form (Potyondy's soil–body interface,
    Wong's ``tau = c_a + sigma tan(delta)``): ``a = g sin(theta) - mu g
    cos(theta) - c_a A / M``, ``c_a`` the contact's adhesion
    (``CONTACT_ADHESION_RATIO`` times the soil's cohesion [Pa]) on the face
    ``A`` [m^2], ``mu`` its friction, ``M`` [kg] the block's mass; <= 0:
    the block holds. Exact where the soil does not deform (rock, a rigid
    soil); on a compressible one the leading edge also compacts fresh soil
    (Bekker's compaction resistance) and this is an upper bound."""
    th = math.radians(theta)
    return (9.81 * (math.sin(th) - mu * math.cos(th))
            - CONTACT_ADHESION_RATIO * p.cohesion * BLOCK_AREA / mass)


def block_distance(p, theta=BLOCK_THETA, mu=BLOCK_MU, mass=BLOCK_MASS, T=BLOCK_TIME,
                   dt=1e-5):
    """The distance [m] the block slides in ``T`` s from release on an
    elastic–plastic interface: the contact's tangential spring and damper
    over the face's nodes (``TANGENT_STIFFNESS_RATIO k_horiz`` [Pa/m] and
    ``2 * 0.5 sqrt(k_t rho t)`` [Pa s/m], over the face's horizontal cells,
    ``A cos(theta)``), slack at release (the push held the block), capped
    at ``c_a A + mu M g cos(theta)`` (:func:`block_acceleration`): ``M x'' =
    M g sin(theta) - F``, ``F = min(K x_s + C x', F_cap)``, the spring's
    stretch ``x_s`` following the slip and held on its cap while it slips;
    integrated at ``dt`` [s]. The spring takes ~15-20 ms to reach its cap,
    and the block gains a head start in speed meanwhile: ``½ a T²`` is
    this law's limit as ``K`` grows (a stiff contact), 13 % short of it for
    dry sand's soft one. One degree of freedom: the nodes' springs taken as
    one, the body's implicit softening (``D`` in
    :func:`mjsoil.cosim.coupler._contact_prepare`, 1 for these blocks) left
    out."""
    th = math.radians(theta)
    kt = TANGENT_STIFFNESS_RATIO * p.k_horiz
    ct = 2.0 * 0.5 * math.sqrt(kt * p.areal_density)
    ah = BLOCK_AREA * math.cos(th)
    k, c = kt * ah, ct * ah
    fd = mass * 9.81 * math.sin(th)
    fcap = fd - mass * block_acceleration(p, theta, mu, mass)   # c_a A + mu M g cos(theta)
    x = v = xs = 0.0
    for _ in range(int(round(T / dt))):
        xs += v * dt
        f = k * xs + c * v
        if abs(f) > fcap:                        # slipping: the spring on its cap
            f = math.copysign(fcap, f)
            xs = (f - c * v) / k
        v += dt * (fd - f) / mass
        x += dt * v
    return x


def block_setting(p):
    """The block's slope [deg], contact friction and mass [kg] on the soil
    ``p``, chosen so that the reference is sharp: the slope 5 deg under the
    soil's own infinite-slope limit under the block (at most
    :data:`BLOCK_THETA`: the soil around holds), ``mu`` (at most
    :data:`BLOCK_MU`) below 0.6 tan(phi) (the interface, not the soil under
    it, shears: ``c_a + mu sigma < c + sigma tan(phi)`` with ``c_a = c``),
    and the mass at least :data:`BLOCK_MASS`, and enough that the adhesion
    takes at most half of ``g (sin(theta) - mu cos(theta))``: the block is
    well beyond its limit (a sticky soil's, 50 kPa of the ``rigid`` preset,
    would hold a 20 kg block on any slope)."""
    mass = BLOCK_MASS
    for _ in range(3):              # the slope's limit depends on the load, the load on the slope
        theta = min(BLOCK_THETA, _limit_angle(p, mass * 9.81 / BLOCK_AREA) - 5.0)
        th = math.radians(theta)
        mu = min(BLOCK_MU, 0.6 * p.tan_phi, 0.6 * math.tan(th))
        drive = 9.81 * (math.sin(th) - mu * math.cos(th))
        mass = max(BLOCK_MASS, 2.0 * CONTACT_ADHESION_RATIO * p.cohesion * BLOCK_AREA / drive)
    return theta, mu, mass


def block_rig(p, theta=BLOCK_THETA, mu=BLOCK_MU, mass=BLOCK_MASS, dt=BLOCK_DT, depth=0.3,
              cell=0.02, ramp=BLOCK_RAMP, settle=BLOCK_SETTLE):
    """A box (0.2 x 0.2 x 0.04 m, ``mass`` [kg]) on the soil ``p`` (a
    :class:`SoilParams`) of a ``theta`` [deg] slope (``depth`` [m] of soil,
    0 = rock at the surface), contact friction ``mu``: put on the soil
    quasi-statically (a support along the slope's normal that carries its
    weight's normal part at first is taken away over ``ramp`` s, then
    ``settle`` s more; a dead load would sink about twice as deep), held
    all along by an uphill push equal to its weight's downhill part, then
    released. Returns ``(model, data, soil, p0, down)``: the box's position
    [m] at release and the unit vector down the slope."""
    xml = f"""<mujoco><option timestep="{dt}" integrator="implicitfast"/><worldbody>
      <body name="b"><freejoint/><geom name="b" type="box" size="0.1 0.1 0.02" mass="{mass}"/>
      </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    a = math.radians(theta)
    nrm = np.array([-math.sin(a), 0.0, math.cos(a)])
    down = np.array([-math.cos(a), 0.0, -math.sin(a)])
    d.qpos[:3] = 0.3 * np.array([math.cos(a), 0.0, math.sin(a)]) + 0.02 * nrm
    d.qpos[3:7] = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
    soil = attach(m, d, preset=p.replace(contact_friction=mu),
                  terrain=_terrain.slope(theta, depth=depth), extent=(-0.7, 0.5, -0.2, 0.2),
                  cell=cell)
    b = m.body("b").id
    w = mass * -m.opt.gravity[2]
    push = -w * math.sin(a) * down
    n_ramp, n_settle = int(round(ramp / dt)), int(round(settle / dt))
    for k in range(n_ramp):
        d.xfrc_applied[b, :3] = push + w * math.cos(a) * (1.0 - (k + 1) / n_ramp) * nrm
        soil.step()
    d.xfrc_applied[b, :3] = push
    soil.step(n_settle)
    p0 = d.qpos[:3].copy()
    d.xfrc_applied[b, :3] = 0.0
    return m, d, soil, p0, down


def block_slide(p, theta=BLOCK_THETA, mu=BLOCK_MU, mass=BLOCK_MASS, T=BLOCK_TIME,
                dt=BLOCK_DT, depth=0.3, cell=0.02):
    """:func:`block_rig` released and ``T`` s watched. Returns times [s],
    distances slid downhill [m] and speeds downhill [m/s], every 10 ms."""
    m, d, soil, p0, down = block_rig(p, theta, mu, mass, dt, depth, cell)
    ts, ss, vs = [], [], []
    every = max(1, int(round(0.01 / dt)))
    for k in range(int(round(T / dt)) // every):
        soil.step(every)
        ts.append((k + 1) * every * dt)
        ss.append(float((d.qpos[:3] - p0) @ down))
        vs.append(float(d.qvel[:3] @ down))
    return np.array(ts), np.array(ss), np.array(vs)


def slide_acceleration(t, v, t0=BLOCK_SETTLE_SLIDE):
    """The block's acceleration [m/s^2]: the least-squares slope of its
    speed ``v`` [m/s] against time ``t`` [s] from ``t0`` on (past the
    contact's elastic build-up at release: the tangential springs take
    ~20 ms to reach their cap, and the block gains a head start in speed
    meanwhile, which shows in the distance but not in the slope)."""
    sel = t >= t0
    return float(np.polyfit(t[sel], v[sel], 1)[0])


def _block_checks(name, p):
    """The block on ``depth`` 0.3 m of the soil and on bare rock (depth 0:
    the soil's contact law on nodes that do not move, where the reference
    is exact), each: its acceleration and its distance."""
    theta, mu, mass = block_setting(p)
    th = math.radians(theta)
    sigma = mass * 9.81 * math.cos(th) / BLOCK_AREA
    acc = block_acceleration(p, theta, mu, mass)
    ref = block_distance(p, theta, mu, mass)
    # under and around the box the slope itself may be past this soil's limit
    flows = theta >= _limit_angle(p, mass * 9.81 / BLOCK_AREA)
    checks, curves = [], []
    tr = np.linspace(0.0, BLOCK_TIME, 26)
    for depth in (0.3, 0.0):
        where = f"{depth * 100:.0f} cm of soil" if depth > 0.0 else "bare rock, this soil's contact"
        case = (f"box {mass:.0f} kg on {theta:.1f} deg, {where}, mu {mu:.3f}, c_a "
                f"{p.cohesion / 1e3:.2f} kPa, sigma {sigma / 1e3:.1f} kPa, T {BLOCK_TIME} s "
                f"(rigid-plastic 1/2 a T^2 {0.5 * acc * BLOCK_TIME ** 2:.4f} m)"
                + (" (the slope is past this soil's infinite-slope limit: it flows too)"
                   if flows and depth > 0.0 else ""))
        try:
            t, s, v = block_slide(p, theta, mu, mass, depth=depth)
            sim, a_sim = float(s[-1]), slide_acceleration(t, v)
        except SoilDivergenceError as e:         # an unstable coupling is a failed check
            t, s, sim, a_sim = np.zeros(0), np.zeros(0), math.nan, math.nan
            case += f" [{str(e)[:60]}...]"
        checks += [Check("sliding block", case, name,
                         f"acceleration downhill, {BLOCK_SETTLE_SLIDE}-{BLOCK_TIME} s [m/s^2]",
                         a_sim, acc, BLOCK_TOL,
                         reference="interface Mohr-Coulomb: g (sin(theta) - mu cos(theta)) "
                                   "- c_a A / M"),
                   Check("sliding block", case, name, "distance downhill [m]", sim, ref, BLOCK_TOL,
                         reference="interface Mohr-Coulomb, elastic-plastic (the contact's "
                                   "tangential spring, 1 DOF): block_distance")]
        curves.append(Curve(f"block_{name}", f"{name}: block sliding on a {theta:.0f} deg slope",
                            "time since release [s]", "distance downhill [m]",
                            "on the soil" if depth > 0.0 else "on rock", tuple(t), tuple(s),
                            tuple(tr), tuple(0.5 * acc * tr ** 2), "rigid-plastic 1/2 a t^2"))
    return checks, curves


_BALLS = """
<mujoco>
  <option timestep="0.004" integrator="implicitfast"/>
  <worldbody>
    <body name="A" pos="-0.1 0 0.077"><freejoint/><geom type="sphere" size="0.08" mass="12"/></body>
    <body name="B" pos="0.15 0.05 0.1"><freejoint/><geom type="sphere" size="0.06" mass="6"/></body>
  </worldbody>
</mujoco>
"""


def momentum_residual(p, steps=150):
    """The soil's momentum balance over ``steps`` physics steps of two balls
    (A sliding and spinning, B falling onto the soil), the whole grid stepped:
    returns (|Δp_soil − Σ dt (W + F_ext + F_world − F_on_bodies)| max,
    Σ dt |each term|, substeps)."""
    m = mujoco.MjModel.from_xml_string(_BALLS)
    d = mujoco.MjData(m)
    d.qvel[0:3] = [0.8, 0.1, -0.05]
    d.qvel[3:6] = [0.0, 6.0, 0.0]
    soil = attach(m, d, preset=p, extent=(-0.4, 0.4, -0.3, 0.3), cell=0.02, margin_cells=1000)
    car, cm = soil.carpet, soil.carpet.model
    push = np.zeros((3, cm.ny, cm.nx))
    push[:, :3, :3] = np.array([4.0, -2.0, -30.0])[:, None, None]
    car.f_ext[:] += push
    ext = push.reshape(3, -1).sum(axis=1)
    dt = m.opt.timestep
    g = np.asarray(m.opt.gravity, float)
    w_soil = cm.node_mass * cm.n_masses * g
    mass = m.body_mass[1:3]
    w_bodies = mass.sum() * g

    def p_bodies():
        return mass[0] * d.qvel[0:3] + mass[1] * d.qvel[6:9]

    p0, pb = car.momentum(), p_bodies()
    imp, scale = np.zeros(3), 0.0
    for _ in range(steps):
        soil.step()
        # the soil's weight counts every mass: all must be stepped. (Checked
        # at the step's last substep; a substep without contact earlier in
        # the step would show as a residual of its weight, not pass.)
        if soil.nrect != 1 or tuple(soil.rects[0]) != (0, cm.ny, 0, cm.nx):
            raise RuntimeError("momentum balance not measured: the balls left the soil "
                               "(it stops being stepped)")
        new = p_bodies()
        f_b = (new - pb) / dt - w_bodies
        pb = new
        wf = soil.world_force
        # the bodies' share from the soil masses: less the rock's direct hold
        imp += dt * (w_soil + ext + wf - (f_b - soil.rock_force))
        scale += dt * float((np.abs(w_soil) + np.abs(ext) + np.abs(wf) + np.abs(f_b)).sum())
    return float(np.abs(car.momentum() - p0 - imp).max()), scale, soil.substeps


def _momentum_checks(name, p):
    try:
        err, scale, sub = momentum_residual(p)
        sim, case = err / scale, f"two balls, 4 ms step, {sub} substeps, cell 2 cm"
    except (SoilDivergenceError, RuntimeError) as e:
        sim, case = math.nan, f"two balls, 4 ms step [{str(e)[:60]}...]"
    return [Check("momentum balance", case, name, "residual / impulses [-]", sim, 0.0,
                  MOMENTUM_TOL, rel=False,
                  reference="dp_soil = dt (W + F_ext + F_world(diag) - (F_on_bodies(MuJoCo) - F_rock))")]


def run(preset, *, quick=False, progress=None):
    """The suite on ``preset`` (a name or SoilParams): see the module's
    docstring. ``progress(str)`` is told each step."""
    p = _presets.get(preset) if isinstance(preset, str) else preset
    name = p.name
    say = progress or (lambda s: None)
    checks, curves = [], []
    say(f"slope {name}: slopes holding")
    c, cu = _slope_checks(name, p, quick)
    checks += c; curves += cu
    say(f"slope {name}: sliding block")
    c, cu = _block_checks(name, p)
    checks += c; curves += cu
    say(f"slope {name}: momentum balance")
    checks += _momentum_checks(name, p)
    return checks, curves
