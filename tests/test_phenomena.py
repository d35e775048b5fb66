"""Phenomena of real rovers on the real soil (DESIGN §7: "phenomena (traces,
packing, sinking, climbing)").

Every test runs a bundled rover (or a single-wheel rig) on a calibrated
preset through :func:`mjsoil.cosim.coupler.attach`, for a few simulated seconds,
and asserts a physical outcome: sinking and settling, lasting ruts,
slip-sinkage, skidding and creep on slopes, the substratum stopping a heavy
rover, rolling on rock, inching up a bank, and action-reaction between soil
and bodies. The numbers quoted in the docstrings were measured with the
presets of this revision (2 ms MuJoCo step, 2 cm cells).
"""
import math

import mujoco
import numpy as np
import pytest

from mjsoil.vehicles import controllers, rovers
from mjsoil import terramechanics
from mjsoil.soil import presets, terrain
from mjsoil.cosim.coupler import attach

DT = 0.002                     # the bundled rovers' MuJoCo step [s]
WHEELS4 = ("fl", "fr", "rl", "rr")


# --------------------------------------------------------------------------- helpers
def _rover(name="rover4", preset="dry_sand", terr=None, extent=(-1.0, 1.0, -0.8, 0.8),
           model=None, **kw):
    m = model if model is not None else rovers.load_model(name)
    d = mujoco.MjData(m)
    soil = attach(m, d, preset=preset, terrain=terr, extent=extent, **kw)
    return m, d, soil


def _run(m, d, soil, ctl, seconds, t0=0.0, each=None):
    """Step ``seconds`` with controller ``ctl`` (called with the time since ``t0``);
    ``each(k)`` after every step."""
    for k in range(int(round(seconds / m.opt.timestep))):
        if ctl is not None:
            d.ctrl[:] = ctl(d.time - t0, m, d)
        soil.step()
        if each is not None:
            each(k)


def _wheel_geoms(m):
    return [m.geom(f"wheel_{w}_geom").id for w in WHEELS4]


def _lowest(m, d, geoms):
    mujoco.mj_kinematics(m, d)
    return rovers.lowest_point(m, d, geoms)


def _on_slope(d, angle_deg, height=0.232):
    """Pose rover4's free joint on a slope rising along +x through the origin:
    pitched nose-up by the slope angle, chassis ``height`` above the plane
    along its normal (wheels 2 mm clear, as on flat ground)."""
    a = math.radians(angle_deg)
    d.qpos[:3] = height * np.array([-math.sin(a), 0.0, math.cos(a)])
    d.qpos[3:7] = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]


def _wheel_rig(radius=0.16, half_width=0.05, load=15.0, hold_x=False):
    """A single rigid wheel under a carriage of ``load`` kg on a slide-z (and,
    unless ``hold_x``, slide-x) rig; the wheel is driven by a stiff velocity
    servo (``ctrl[0]`` = wheel speed [rad/s], 200 N m cap)."""
    return rovers.wheel_rig_xml(radius, half_width, carriage_mass=load, wheel_mass=3.0, kv=300.0,
                                force_limit=200.0, timestep=DT, slide_x=not hold_x)


# --------------------------------------------------------------------------- sinking
def test_parked_rover_sinks_settles_and_stays_put():
    """rover4 (50 kg) lowered quasi-statically onto dry sand (an upward
    support on the chassis taken away over 2 s, then 1 s to settle): each
    wheel sinks as Bekker's pressure over the wheel's true arc says for a
    wheel pressed straight down, carrying on both arcs
    (``bekker_wheel_sinkage_exact(W/4, D, b, contact="both")`` = 14.2 mm;
    measured 14.9 mm, +5 %; the closed form, for a rolling wheel, is 22.0 mm),
    within the 10 % the static-wheel target allows. Every wheel carries a
    quarter of the weight, the soil under it is at rest (measured: fastest
    mass 0.2 mm/s), and over the next 2 s the rover neither moves (< 1 mm)
    nor sinks further (< 0.5 mm)."""
    m, d, soil = _rover()
    wg = _wheel_geoms(m)
    ch = m.body("chassis").id
    weight = m.body_subtreemass[ch] * -m.opt.gravity[2]
    n = int(2.0 / DT)
    for k in range(n):
        d.xfrc_applied[ch, 2] = weight * (1.0 - (k + 1) / n)
        soil.step()
    d.xfrc_applied[ch, 2] = 0.0
    soil.step(int(1.0 / DT))
    mujoco.mj_kinematics(m, d)
    sinks = np.array([-rovers.lowest_point(m, d, [g]) for g in wg])
    bk = presets.bekker("dry_sand")
    wheel = m.geom_size[wg[0]]                     # cylinder: radius, half width
    z_ref = terramechanics.bekker_wheel_sinkage_exact(
        weight / 4, 2 * wheel[0], 2 * wheel[1], bk.n, bk.k_c, bk.k_phi, contact="both")
    np.testing.assert_allclose(sinks, z_ref, rtol=0.10)
    assert np.ptp(sinks) < 1e-4                    # symmetric rover, symmetric sinkage
    loads = np.array([soil.geom_wrench(g)[2] for g in wg])
    np.testing.assert_allclose(loads, weight / 4, rtol=1e-3)
    st = soil.carpet.state
    assert float(np.sqrt((st.vel ** 2).sum(axis=0)).max()) < 1e-3, "soil not at rest"
    assert np.abs(d.qvel[:3]).max() < 1e-4, f"not settled: chassis speed {d.qvel[:3]} m/s"
    x1 = d.qpos[:3].copy()
    sink1 = -_lowest(m, d, wg)
    slip0 = st.slip.copy()
    soil.step(int(2.0 / DT))
    assert np.linalg.norm(d.qpos[:3] - x1) < 1e-3
    assert -_lowest(m, d, wg) - sink1 < 5e-4
    assert float((st.slip - slip0).max()) < 1e-4, "the soil under a parked rover slips"
    assert np.isfinite(d.qpos).all()


def test_driving_leaves_a_lasting_rut():
    """rover4 drives across dry sand at full throttle (~0.85 m/s). Under the
    wheel tracks (y = +-0.3 m) between x = 0.4 and 1.0 m the soil is left
    ~26 mm lower, and 1 s after the last wheel has left it is still there,
    plastic (compaction + excavation, not elastic sag), while the soil
    between and outside the tracks is untouched (< 2 mm)."""
    m, d, soil = _rover(extent=(-0.8, 3.2, -0.7, 0.7))
    c, cm = soil.carpet, soil.carpet.model
    soil.step(250)
    ctl = controllers.ConstantDrive(1.0)
    rear_clear = 1.0 + 0.2 + 0.16          # the rear wheels' centre past x = 1.0 + margin + r
    for _ in range(int(5.0 / DT)):
        d.ctrl[:] = ctl(d.time, m, d)
        soil.step()
        if d.xpos[m.body("wheel_rl").id][0] > rear_clear:
            break
    assert d.xpos[m.body("wheel_rl").id][0] > rear_clear, "the rover did not get past the rut zone"
    at_leave = c.sinkage().copy()
    soil.step(int(1.0 / DT))           # the rover drives on, 1 s later
    sink = c.sinkage()
    plastic = c.plastic_deformation()
    ix = (cm.x > 0.4) & (cm.x < 1.0)
    ay = np.abs(cm.y)
    track = (np.abs(ay - 0.3) <= 0.03)[:, None] & ix[None, :]
    beside = (((ay >= 0.08) & (ay <= 0.2)) | (ay >= 0.42))[:, None] & ix[None, :]
    rut = float(sink[track].mean())
    assert rut > 0.015, f"rut depth {rut * 1e3:.1f} mm under the wheel path"
    assert float(sink[track].min()) > 0.010
    assert float(np.abs(sink[beside]).max()) < 0.002
    assert rut > 10 * max(float(np.abs(sink[beside]).mean()), 1e-4)
    # lasting: still there 1 s later, and permanent (plastic)
    assert rut > 0.95 * float(at_leave[track].mean())
    assert float(plastic[track].mean()) > 0.9 * rut


def test_spinning_wheel_digs_deeper_than_rolling():
    """Slip-sinkage. A rigid wheel (r 0.16 m, 0.10 m wide, 18 kg load) driven
    at 3 rad/s for 2 s on dry sand (35 mm static sinkage): free to advance
    it rolls at low slip (~12 %) and runs at ~26 mm sinkage; held in x
    (100 % slip) it digs itself in to ~94 mm. Spinning must dig at least
    twice as deep as rolling."""
    res = {}
    for hold in (False, True):
        m = mujoco.MjModel.from_xml_string(_wheel_rig(hold_x=hold))
        d = mujoco.MjData(m)
        soil = attach(m, d, preset="dry_sand", extent=(-0.5, 1.5, -0.3, 0.3))
        soil.step(250)                                  # static sinkage first
        x0 = 0.0 if hold else float(d.qpos[m.joint("rig_x").qposadr[0]])
        q0 = float(d.qpos[m.joint("spin").qposadr[0]])
        d.ctrl[0] = 3.0
        soil.step(int(2.0 / DT))
        dx = 0.0 if hold else float(d.qpos[m.joint("rig_x").qposadr[0]]) - x0
        turn = (float(d.qpos[m.joint("spin").qposadr[0]]) - q0) * 0.16
        slip = 1.0 - dx / turn
        sink = -_lowest(m, d, [m.geom("wheel_geom").id])
        res[hold] = (slip, sink)
        assert np.isfinite(d.qpos).all()
    (slip_roll, sink_roll), (slip_spin, sink_spin) = res[False], res[True]
    assert slip_roll < 0.2 and slip_spin > 0.99
    assert sink_roll > 0.005
    assert sink_spin > 2.0 * sink_roll, (
        f"spinning {sink_spin * 1e3:.1f} mm vs rolling {sink_roll * 1e3:.1f} mm")


# --------------------------------------------------------------------------- slopes
def _braked_on_slope(ang, seconds=2.0):
    """rover4 braked on a dry-sand slope of ``ang`` degrees: 0.5 s to settle,
    then ``seconds`` watched. Returns the chassis' slide downhill [m], how
    far the wheels rolled [m], the soil's plastic slip growth [m] (all
    masses, and mean under the wheels at the end), the fastest soil mass and
    chassis speed seen [m/s], the tyres' friction use |f_t| / (mu f_n) of the
    carrying contacts at the end, and how far any soil mass moved over the
    last 0.5 s [m]."""
    m, d, soil = _rover(terr=terrain.slope(ang), extent=(-1.6, 1.0, -0.7, 0.7))
    _on_slope(d, ang)
    ctl = controllers.Brake()
    _run(m, d, soil, ctl, 0.5)
    st, c = soil.carpet.state, soil.carpet
    p0 = d.qpos[:3].copy()
    slip0 = st.slip.copy()
    spin = [m.joint(f"spin_{w}").qposadr[0] for w in WHEELS4]
    q0 = d.qpos[spin].copy()
    seen = dict(soil=0.0, chassis=0.0, soil_late=0.0)
    n = int(round(seconds / DT))
    late = {}

    def each(k):
        v = float(np.sqrt((st.vel ** 2).sum(axis=0)).max())
        seen["soil"] = max(seen["soil"], v)
        if k >= n - int(round(0.5 / DT)):
            seen["soil_late"] = max(seen["soil_late"], v)
        seen["chassis"] = max(seen["chassis"], float(np.linalg.norm(d.qvel[:3])))
        if k == n - int(round(0.5 / DT)):
            late["u"] = st.u.copy()
    _run(m, d, soil, ctl, seconds, each=each)
    a = math.radians(ang)
    down = np.array([-math.cos(a), 0.0, -math.sin(a)])        # downhill, along the slope
    mask = soil.cgeom >= 0
    fn = c.contact["f"][mask]
    ftan = np.linalg.norm(soil.ft[:, mask], axis=0)
    # the tyres' friction use: the share of the carrying contacts at their
    # cap (each capped at mu times its normal force of the substep before,
    # plus the soil's adhesion c A on the cell), and the whole tread's
    # |f_t| / (mu f_n + c A)
    carry = fn > 0.05 * fn.max()
    cap = soil.mu * fn + soil.adhesion
    at_cap = float(np.mean(ftan[carry] >= 0.999 * cap[carry]))
    use = float(ftan.sum() / cap.sum())
    grow = st.slip - slip0
    return dict(slide=float((d.qpos[:3] - p0) @ down),
                rolled=float(np.abs(d.qpos[spin] - q0).max()) * 0.16,
                slip=float(grow.max()), slip_under=float(grow[-1][mask].mean()),
                v_soil=seen["soil"], v_soil_late=seen["soil_late"], v_chassis=seen["chassis"],
                at_cap=at_cap, friction_use=use,
                moved=float(np.abs(st.u - late["u"]).max()), finite=np.isfinite(d.qpos).all())


def test_braked_rover_skids_down_a_steep_sand_slope():
    """rover4 braked (Brake: P-D hold of every wheel, up to the 30 N m stall
    torque) on dry sand (φ = 28°, c = 1.04 kPa). Under the wheels' ~25 kPa
    the soil's friction is about tan φ + c/σ = 0.57 (29.7°), the tyre's
    contact friction μ = 0.8 (38.7°): between the two the soil fails first.
    The onset is bracketed: at 28° the rover holds (measured -4.8 mm in 2 s,
    soil slip growth 2.3 mm); at 34° the brakes hold the wheels (they turn
    1.5 mm) but the soil under them cannot: the rover skids 1.24 m in 2 s.
    It is the soil that fails, not the tyre: most tyre contacts stay below
    their friction cap mu f_n + c A (a sliding tyre has every carrying
    contact at its cap and uses all of it; measured: the treads use 0.56 of
    it, 12 % of the carrying contacts, at the patch's edges, are at the cap) while
    the soil's anchors under the wheels slip by a contact length (mean
    82 mm per mass in contact, 146 mm at most): the material is carried
    along under the locked wheels. The soil moves no faster than twice the
    rover (measured 1.17 vs 0.73 m/s)."""
    hold = _braked_on_slope(28.0)
    assert abs(hold["slide"]) < 0.01, f"braked rover slid {hold['slide'] * 1e3:.1f} mm at 28 deg"
    assert hold["slip"] < 5e-3
    r = _braked_on_slope(34.0)
    assert r["slide"] > 0.2, f"braked rover slid only {r['slide'] * 1e3:.1f} mm in 2 s on 34 deg"
    assert r["rolled"] < 0.01 * r["slide"], f"wheels turned {r['rolled']:.3f} m: rolling, not a skid"
    # the soil fails, the tyre does not slide on it
    assert r["at_cap"] < 0.5, f"{r['at_cap']:.0%} of the tyre contacts slide at their cap"
    assert r["friction_use"] < 0.8, f"the treads use {r['friction_use']:.2f} of their friction"
    assert r["slip_under"] > 0.03, f"soil under the wheels slipped {r['slip_under'] * 1e3:.1f} mm"
    assert r["v_soil"] < 2.0 * r["v_chassis"], (r["v_soil"], r["v_chassis"])
    assert hold["finite"] and r["finite"]


def test_braked_rover_holds_below_the_soils_friction_angle():
    """The same rover on 25° (below φ = 28°) holds: it moves less than 1 cm
    in 2 s once settled (measured -2.7 mm), and so does the soil under it:
    plastic slip grows by less than 5 mm in those 2 s (measured 1.7 mm, in
    the first moments), no soil mass moves more than 0.5 mm over the last
    0.5 s (measured 0.18 mm: a jitter of ~0.04 m/s, no slip), the soil is at
    rest at the end (every mass slower than 0.1 m/s over the last 0.5 s;
    measured 0.042 m/s at most; 0.16 m/s while it settles), and the tyres do
    not slide (their contacts' friction use stays below the cap: measured
    0.23 of mu f_n + c A, none at the cap)."""
    r = _braked_on_slope(25.0)
    assert abs(r["slide"]) < 0.01
    assert r["slip"] < 5e-3, f"soil slipped {r['slip'] * 1e3:.1f} mm under a holding rover"
    assert r["moved"] < 5e-4, f"a soil mass moved {r['moved'] * 1e3:.2f} mm in the last 0.5 s"
    assert r["v_soil_late"] < 0.1
    assert r["at_cap"] < 0.1 and r["friction_use"] < 0.8
    assert r["finite"]


def test_parked_rover_on_15_degree_sand_slope_creeps_less_than_1cm_in_10s():
    """rover4 braked on a 15 deg dry-sand slope: after a 1 s settling (it
    sinks and moves ~3 cm while the shear under the wheels builds up), it
    creeps less than 1 cm in the next 10 s (measured: 0.34 mm): the
    stick-slip contact and the elasto-plastic anchors give real stiction."""
    m, d, soil = _rover(terr=terrain.slope(15.0), extent=(-1.4, 1.0, -0.7, 0.7))
    _on_slope(d, 15.0)
    ctl = controllers.Brake()
    _run(m, d, soil, ctl, 1.0)
    p0 = d.qpos[:3].copy()
    _run(m, d, soil, ctl, 10.0)
    creep = float(np.linalg.norm(d.qpos[:3] - p0))
    assert creep < 0.01, f"creep {creep * 1e3:.2f} mm in 10 s"


# --------------------------------------------------------------------------- substratum
MUD_DEPTH = 0.1


@pytest.fixture(scope="module")
def heavy_rover_on_mud():
    """rover4 with a 400 kg payload (450 kg, ~1.1 kN per wheel) on mud only
    0.1 m deep, 2 s: the lowest tyre point at every step, the soil's lowest
    height above the substratum every 25 steps, and the final sinkage map."""
    m = rovers.load_model("rover4")
    b = m.body("chassis").id
    m.body_mass[b] += 400.0
    m.body_inertia[b] *= (36.0 + 400.0) / 36.0
    m, d, soil = _rover(model=m, preset="mud", terr=terrain.flat(depth=MUD_DEPTH),
                        extent=(-0.8, 0.8, -0.6, 0.6))
    wg = _wheel_geoms(m)
    sub = soil.carpet.model.substratum
    low, gap = [], []

    def each(k):
        low.append(_lowest(m, d, wg))
        if k % 25 == 0:
            gap.append(float((soil.carpet.surface() - sub).min()))

    _run(m, d, soil, None, 2.0, each=each)
    assert np.isfinite(d.qpos).all()
    return dict(low=np.array(low), gap=np.array(gap), sink=soil.carpet.sinkage().copy())


def test_heavy_rover_on_shallow_mud_sinks_to_the_substratum(heavy_rover_on_mud):
    """Mud bears ~30 kPa whatever the sinkage (n = 0.2), too little for
    ~1.1 kN per wheel, so the wheels of the 450 kg rover4 sink through the
    whole 0.1 m layer until the rigid substratum stops them, and they stay
    there (measured: at rest at -103.4 mm after 0.3 s). The soil's sinkage
    reaches the depth and never exceeds it: no soil mass ever goes below the
    substratum."""
    r = heavy_rover_on_mud
    low, sink = r["low"], r["sink"]
    assert float(sink.max()) == pytest.approx(MUD_DEPTH, abs=1e-6)
    assert float(sink.max()) <= MUD_DEPTH + 1e-12
    assert float(r["gap"].min()) >= -1e-12, "a soil mass went below the substratum"
    assert low[-1] < -MUD_DEPTH + 0.005, f"wheels stopped at {low[-1] * 1e3:.1f} mm"
    assert abs(low[-1] - low[-250]) < 2e-4, "still sinking after 1.5 s"


def test_heavy_rover_tyres_never_go_below_the_substratum(heavy_rover_on_mud):
    """The tyres may enter the soil masses resting on the rock only by the
    contact's penetration: never more than 5 mm below the substratum."""
    low = heavy_rover_on_mud["low"]
    assert low.min() > -MUD_DEPTH - 0.005, f"tyres went to {low.min() * 1e3:.1f} mm"


def test_wheel_on_zero_soil_depth_rolls_as_on_rock():
    """rover4 at throttle 0.5 for 3 s: on soil of depth 0 (rock at the
    surface) it must roll as far as on MuJoCo's rigid floor, within 5 %
    (on 0.3 m of dry sand it rolls ~27 % less)."""
    dist = {}
    for case in ("floor", "rock"):
        m = rovers.load_model("rover4", floor=(case == "floor"))
        d = mujoco.MjData(m)
        if case == "floor":
            stepper = lambda n=1: mujoco.mj_step(m, d, n)  # noqa: E731
        else:
            soil = attach(m, d, preset="dry_sand", terrain=terrain.flat(depth=0.0),
                          extent=(-0.8, 3.0, -0.6, 0.6))
            stepper = soil.step
        stepper(250)
        x0 = float(d.qpos[0])
        ctl = controllers.ConstantDrive(0.5)
        for _ in range(int(3.0 / DT)):
            d.ctrl[:] = ctl(d.time, m, d)
            stepper()
        dist[case] = float(d.qpos[0]) - x0
    assert dist["floor"] > 1.0
    assert dist["rock"] == pytest.approx(dist["floor"], rel=0.05)


# --------------------------------------------------------------------------- gait
def test_peristaltic_gait_climbs_a_sand_bank_where_wheels_dig_in():
    """Marsokhod (72 kg, six r 0.15 m wheels) facing a 15 cm bank of loose
    dry sand (terrain.step at x = 0.9 m, 0.3 m of soil everywhere), 6 s:

    * wheels only (WheelsOnly, full throttle) reach the bank foot in ~1 s,
      then spin there and dig themselves in: 0.37 m, front wheel centre at
      z = 0.11 m, below the bank top;
    * the inch-worm gait (PeristalticGait, lift 0.8 to put the front segment
      onto the bank, assist 0.5 throttle on the free wheels) puts the front
      and middle segments on top: 0.84 m, front wheel centre at z = 0.29 m.
    """
    rise, res = 0.15, {}
    for name, kw in (("wheels_only", {}), ("peristaltic", dict(lift=0.8, assist=0.5))):
        m, d, soil = _rover("marsokhod", terr=terrain.step(x0=0.9, rise=rise),
                            extent=(-1.0, 2.6, -0.7, 0.7))
        ctl = controllers.make(name, m, **kw)
        soil.step(250)
        x0 = float(d.subtree_com[1][0])
        _run(m, d, soil, ctl, 6.0, t0=d.time)
        res[name] = (float(d.subtree_com[1][0]) - x0, float(d.xpos[m.body("wheel_fl").id][2]))
        assert np.isfinite(d.qpos).all()
    (dw, zw), (dg, zg) = res["wheels_only"], res["peristaltic"]
    assert dw > 0.2                        # the wheels did reach the bank
    assert zw < rise, f"wheels alone got the front wheel up ({zw:.3f} m)"
    assert zg > rise + 0.08, f"gait front wheel at z = {zg:.3f} m, not on the bank"
    assert dg > 1.5 * dw, f"gait {dg:.3f} m vs wheels {dw:.3f} m in 6 s"


# --------------------------------------------------------------------------- action-reaction
def test_soil_forces_balance_body_wrenches_each_step():
    """Every step of rover4 driving and turning on dry sand: the sum of the
    forces on the soil masses equals minus the sum of the soil wrenches on
    the bodies, and so do the torques about one arbitrary reference point
    (each body's torque is about its own centre of mass, moved to the
    reference with (xipos - ref) x F), to round-off; xfrc_applied reads back
    the user's own value (none here), the soil's wrench is not left in it."""
    m, d, soil = _rover(extent=(-1.0, 2.5, -1.2, 1.2))
    assert soil.substeps == 1   # the per-mass forces of the last substep are the step's
    c, cm = soil.carpet, soil.carpet.model
    ctl = controllers.ConstantDrive(0.8, steer=0.4)
    ref = np.array([0.3, -0.2, 0.5])
    bodies = np.unique(soil.geom_body)
    nstep = worst_f = worst_t = worst_s = 0.0
    for k in range(400):
        d.ctrl[:] = ctl(d.time, m, d)
        soil.step()
        wb = soil.wrench_body
        mask = soil.cgeom >= 0
        if not mask.any():
            continue
        nstep += 1
        f = c.contact["n"] * c.contact["f"] + soil.ft                 # force on each mass [N]
        p = np.stack([cm.x[None, :] + c.state.u[0, -1], cm.y[:, None] + c.state.u[1, -1],
                      soil.rest_top + c.state.u[2, -1]])
        fm, pm = f[:, mask].T, p[:, mask].T
        scale = float(np.abs(fm).sum()) + 1.0
        worst_s = max(worst_s, float(np.abs(fm.sum(0) - soil.soil_force).max()) / scale)
        worst_f = max(worst_f, float(np.abs(wb[:, :3].sum(0) + soil.soil_force).max()) / scale)
        tau_soil = np.cross(pm - ref, fm).sum(0)
        tau_body = (wb[:, 3:] + np.cross(d.xipos - ref, wb[:, :3])).sum(0)
        worst_t = max(worst_t, float(np.abs(tau_body + tau_soil).max()) / scale)
        assert not d.xfrc_applied.any()
    assert nstep > 300
    assert worst_s < 1e-12 and worst_f < 1e-12 and worst_t < 1e-12, (worst_s, worst_f, worst_t)
    yaw = 2.0 * math.atan2(d.qpos[6], d.qpos[3])
    assert yaw > 0.05, f"yaw {yaw:.3f} rad: it did not turn (torques about z not exercised)"


def test_soil_under_a_braked_rover_on_a_20_degree_slope_comes_to_rest():
    """rover4 braked on a 20° dry-sand slope (below φ = 28°): not only the
    chassis holds, the soil under the wheels does too. Once settled (1 s)
    every soil mass moves slower than 0.1 m/s and no mass slips more than
    1 mm in the next second (Mohr–Coulomb: the soil's strength exceeds the
    downhill pull; before the neighbour links followed the slipping material,
    20 masses in the ruts ran at 10-15 m/s with 18-23 m of slip in 2.5 s)."""
    m, d, soil = _rover(terr=terrain.slope(20.0), extent=(-1.6, 1.0, -0.7, 0.7))
    _on_slope(d, 20.0)
    ctl = controllers.Brake()
    _run(m, d, soil, ctl, 1.0)
    st = soil.carpet.state
    slip0 = st.slip.copy()
    vmax = [0.0]

    def watch(k):
        vmax[0] = max(vmax[0], float(np.sqrt((st.vel ** 2).sum(axis=0)).max()))
    _run(m, d, soil, ctl, 1.0, each=watch)
    assert vmax[0] < 0.1, f"soil mass at {vmax[0]:.3f} m/s under a braked rover"
    grow = float((st.slip - slip0).max())
    assert grow < 1e-3, f"a soil mass slipped {grow * 1e3:.1f} mm in 1 s"
    assert soil.carpet.kinetic_energy() < 0.01
