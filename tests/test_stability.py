"""Stability on hard cases (DESIGN §7): drops, full-torque spinning, a
high-speed impact, a flip, the stiffest and a very soft soil, and the
configurations that cannot be integrated.

Each run asserts: no NaN; the rover's mechanical energy (kinetic + gravity +
joint springs, MuJoCo's ``mjENBL_ENERGY``) never exceeds its initial value
plus the work the actuators did (the soil is passive: it can store and give
back, never create); no soil mass below the rigid substratum; and, where
the configuration is unstable, a clear error (SoilDivergenceError or
ValueError) that names what diverged and what to change.
"""
import math

import mujoco
import numpy as np
import pytest

from mjsoil.vehicles import controllers, rovers
from mjsoil.soil import presets
from mjsoil.soil.carpet import Carpet, SoilDivergenceError
from mjsoil.cosim import coupler
from mjsoil.cosim.coupler import attach

DT = 0.002


def _watch(m, d, soil, ctl, seconds, every=25, each=None):
    """Step with energy bookkeeping. Returns a dict: E0, E (final), W (work of
    all actuators), excess = max_k (E_k - E_0 - W_0..k) [J] (> 0 is energy
    from nowhere), gap = lowest (soil surface - substratum) seen [m], the
    steps run. ``each()`` is called after every step."""
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    mujoco.mj_forward(m, d)
    e0 = float(d.energy.sum())
    work = 0.0
    excess = -np.inf
    gap = np.inf
    sub = soil.carpet.model.substratum
    n = int(round(seconds / m.opt.timestep))
    for k in range(n):
        if ctl is not None:
            d.ctrl[:] = ctl(d.time, m, d)
        soil.step()
        # mj_step1 computed d.energy of the state this step started from; the
        # actuators' work up to that state is `work`, then this step's
        e = float(d.energy.sum())
        assert np.isfinite(e) and np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all(), \
            f"non-finite state at t = {d.time:.4f} s"
        excess = max(excess, e - e0 - work)
        work += float(d.actuator_force @ d.actuator_velocity) * m.opt.timestep
        if k % every == 0 or k == n - 1:
            gap = min(gap, float((soil.carpet.surface() - sub).min()))
        if each is not None:
            each()
    return dict(E0=e0, E=e, W=work, excess=excess, gap=gap, steps=n)


def _check(r, tol_rel=0.005, tol_abs=1.0):
    """Energy bounded by what the motors put in, soil above the rock."""
    scale = max(abs(r["E0"]), abs(r["W"]))
    assert r["excess"] <= tol_abs + tol_rel * scale, (
        f"energy from nowhere: {r['excess']:.2f} J (E0 {r['E0']:.1f} J, motor work "
        f"{r['W']:.1f} J)")
    assert r["gap"] >= -1e-12, f"soil {-r['gap'] * 1e3:.3f} mm below the substratum"


def _rover4(preset="dry_sand", extent=(-1.0, 1.0, -0.8, 0.8), obstacles=(), **kw):
    m = rovers.load_model("rover4", obstacles=obstacles)
    d = mujoco.MjData(m)
    return m, d, lambda: attach(m, d, preset=preset, extent=extent, **kw)


def test_drop_2m_onto_sand():
    """rover4 dropped from 2 m (6.3 m/s at impact, 981 J) onto dry sand: it
    digs in (~9 cm), comes to rest, and never gains energy."""
    m, d, make = _rover4()
    d.qpos[2] += 2.0
    soil = make()
    r = _watch(m, d, soil, None, 2.0)
    _check(r)
    assert r["E"] < 0.2 * r["E0"]                 # the soil absorbed the fall
    assert np.abs(d.qvel[:3]).max() < 0.05
    sink = float(soil.carpet.sinkage().max())
    assert 0.01 < sink <= 0.3 + 1e-12
    assert d.qpos[2] > 0.0                         # on the soil, not through it


@pytest.fixture(scope="module")
def against_a_wall():
    """rover4 at full torque (FullTorque, 30 N m per wheel) for 30 s with its
    nose against a rigid wall (an obstacle box). ~12 s wall on one core."""
    wall = dict(type="box", pos=(0.75, 0.0, 0.5), size=(0.2, 1.0, 0.5))
    m, d, make = _rover4(obstacles=[wall])
    soil = make()
    r = _watch(m, d, soil, controllers.FullTorque(), 30.0, every=100)
    return m, d, soil, r


@pytest.mark.slow
def test_full_torque_30s_against_a_wall(against_a_wall):
    """Stable for 30 s against the wall: the motors put in ~17 kJ, all
    dissipated; the soil never deeper than its 0.3 m; the chassis does not
    pass the wall."""
    m, d, soil, r = against_a_wall
    _check(r)
    assert r["W"] > 1e4
    assert float(soil.carpet.sinkage().max()) <= 0.3 + 1e-12
    assert d.qpos[0] < 0.75 - 0.2 - 0.45 + 0.01    # the chassis did not pass the wall


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="since the contact's adhesion (mu f_n + c A) the wheels "
                   "grip the soil they spin on and dig 66 mm in 30 s, not the 0.1-0.3 m they "
                   "dug before (with the adhesion off: > 0.1 m, but then a driven wheel on dry "
                   "sand cannot roll); slip sinkage under a stalled, spinning wheel is to be "
                   "checked against a reference (issue #11)")
def test_full_torque_against_a_wall_digs_in(against_a_wall):
    """The wheels spin in place and excavate toward the substratum (0.3 m)."""
    m, d, soil, r = against_a_wall
    assert float(soil.carpet.sinkage().max()) > 0.1


def test_impact_5mps_into_a_rigid_step():
    """rover4 launched at 5 m/s (wheels spinning at the matching 31 rad/s)
    on dry sand into a 15 cm rigid box step (MuJoCo contact) 0.6 m ahead:
    no NaN, no energy gain, it does not pass through the step."""
    step = dict(type="box", pos=(1.5, 0.0, 0.0), size=(0.4, 1.0, 0.15))
    m, d, make = _rover4(obstacles=[step], extent=(-1.0, 2.5, -0.8, 0.8))
    soil = make()
    soil.step(250)
    d.qvel[0] = 5.0
    for w in ("fl", "fr", "rl", "rr"):
        d.qvel[m.joint(f"spin_{w}").dofadr[0]] = 5.0 / 0.16
    wheel = m.body("wheel_fl").id
    path = []
    r = _watch(m, d, soil, None, 1.5, each=lambda: path.append(d.xpos[wheel].copy()))
    _check(r)
    path = np.array(path)
    face = 1.5 - 0.4
    assert path[:, 0].max() > face - 0.16 - 0.01, "the rover never reached the step"
    # the front wheel (r 0.16) never gets inside the box: before its face or above its top
    inside = (path[:, 0] > face - 0.16 + 0.01) & (path[:, 2] < 0.15 + 0.16 - 0.01)
    assert not inside.any(), f"front wheel inside the step at {path[inside][0]}"


def test_upside_down_rover_with_spinning_wheels():
    """rover4 started upside down 0.4 m up, wheels at full torque in the air:
    it lands on its chassis, rests on the soil, stays upside down."""
    m, d, make = _rover4()
    d.qpos[2] = 0.4
    d.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]            # 180 deg about x
    soil = make()
    r = _watch(m, d, soil, controllers.FullTorque(), 2.0)
    _check(r)
    assert d.xmat[m.body("chassis").id][8] < -0.99
    assert 0.0 < d.qpos[2] < 0.1                   # chassis (half height 0.08) on the soil
    assert np.abs(d.qvel[:3]).max() < 0.05


def test_rigid_preset_at_the_default_step():
    """The stiffest preset ("rigid", k_phi 2e8) at the bundled 2 ms step: the
    coupler takes the substeps the stability bound asks for (9) and rover4
    drives on it with < 3 mm sinkage, without energy gain."""
    m, d, make = _rover4(preset="rigid", extent=(-1.0, 3.0, -0.8, 0.8))
    soil = make()
    assert soil.substeps > 1
    r = _watch(m, d, soil, controllers.ConstantDrive(1.0), 2.0)
    _check(r)
    assert float(soil.carpet.sinkage().max()) < 0.003
    assert d.qpos[0] > 1.2                         # it drives as on hard ground


def test_very_soft_mud():
    """A very soft mud (mud with k_phi 4 kPa/m^n, no width term, cohesion
    200 Pa, friction 10 deg): rover4 at full throttle sinks to its belly
    (~0.24 m) and gets stuck; bounded, soil never below the rock."""
    soft = presets.get("mud").replace(name="very_soft_mud", k_phi=4e3, k_c=0.0, g_shear=0.0,
                                      cohesion=200.0, friction_angle=10.0)
    m, d, make = _rover4(preset=soft, extent=(-1.0, 2.0, -0.8, 0.8))
    soil = make()
    r = _watch(m, d, soil, controllers.ConstantDrive(1.0), 3.0)
    _check(r)
    sink = float(soil.carpet.sinkage().max())
    assert 0.1 < sink <= 0.3 + 1e-12
    assert d.qpos[0] < 0.5                         # stuck


# --------------------------------------------------------------------------- clear errors
def test_carpet_forced_unstable_substeps_is_a_clear_error():
    """Forcing the rigid carpet to a 2 ms step in one substep is refused,
    with the bound and the fix in the message."""
    c = Carpet("rigid", extent=(-0.2, 0.2, -0.2, 0.2))
    with pytest.raises(ValueError, match=r"exceeds the carpet's stability bound") as e:
        c.step(0.002, substeps=1)
    msg = str(e.value)
    assert "substeps >=" in msg and "omega_max" in msg


def test_soil_divergence_names_the_mass():
    """A soil mass torn out (1 MN upward on one mass of dry sand) is caught
    within the step: SoilDivergenceError names the mass, where it is, how
    fast it moves and what to lower."""
    c = Carpet("dry_sand", extent=(-0.2, 0.2, -0.2, 0.2))
    c.f_ext[2, 10, 12] = 1e6
    with pytest.raises(SoilDivergenceError, match=r"soil diverged at t = ") as e:
        c.step(0.002)
    msg = str(e.value)
    assert "row 10, col 12" in msg and "x = 0.040 m" in msg and "limit 200" in msg
    assert "lower the time step" in msg


def test_non_finite_body_state_is_a_clear_error(tmp_path, monkeypatch):
    """A body state gone non-finite is reported with the time, the dof and
    the knobs to lower (timestep, contact stiffness)."""
    monkeypatch.chdir(tmp_path)          # MuJoCo's warning goes to ./MUJOCO_LOG.TXT
    m, d, make = _rover4()
    soil = make()
    soil.step(10)
    d.qvel[2] = np.nan
    with pytest.raises(SoilDivergenceError, match=r"MuJoCo state diverged at t = ") as e:
        soil.step(2)
    msg = str(e.value)
    assert "model.opt.timestep" in msg and "contact stiffness" in msg


def test_too_large_step_on_rigid_soil_is_bounded_or_a_clear_error():
    """rover4 on the rigid preset at a 10 ms MuJoCo step (5x the default):
    either the energy stays bounded, or the coupler stops with a clear error
    that names the time step."""
    m, d, make = _rover4(preset="rigid")
    m.opt.timestep = 0.01
    d.qpos[2] += 0.5
    soil = make()
    try:
        r = _watch(m, d, soil, None, 3.0)
    except (SoilDivergenceError, ValueError) as e:
        assert "timestep" in str(e)
        return
    _check(r)


def _thrown_rock(x, y):
    """A 2 kg rock of 5 cm radius thrown down at 15 m/s from 0.3 m over the
    point (x, y) [m] of a 1 m x 1 m bed of dry sand, 2 ms steps."""
    xml = f"""<mujoco><option timestep="0.002" integrator="implicitfast"/><worldbody>
      <body name="rock" pos="{x} {y} 0.3"><freejoint/>
        <geom name="rock" type="sphere" size="0.05" mass="2"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", extent=(-0.5, 0.5, -0.5, 0.5))
    d.qvel[2] = -15.0
    return m, d, soil


def test_fast_rock_never_passes_through_the_substratum():
    """A small rock thrown into the sand at 15 m/s stops above the
    substratum (0.3 m down), or the coupler says it cannot resolve it."""
    m, d, soil = _thrown_rock(0.0, 0.0)
    try:
        soil.step(200)
    except (SoilDivergenceError, ValueError) as e:
        assert "diverged" in str(e) or "timestep" in str(e)
        return
    assert d.qpos[2] - 0.05 > -0.3 - 0.005, f"rock bottom at z = {d.qpos[2] - 0.05:.2f} m"


def test_fast_rock_off_a_node_stays_in_its_crater():
    """The rock of the test above, thrown 7 mm and 3 mm off a node, where
    the punched columns' inclined normals push it sideways: over 0.8 s it
    stays in its crater (within its radius of where it went in) and above
    the substratum. Before the coupler's shadow contact (a body under a
    column's surface mass is inside that column's soil) it travelled through
    the soil, its top 0.18 m below the surface of the columns over it (0.4 s:
    28 cm sideways), then fell off the soil's extent."""
    m, d, soil = _thrown_rock(0.007, 0.003)
    r = 0.05
    for _ in range(40):
        soil.step(10)
        assert d.qpos[2] - r > -0.3 - 0.005, f"rock bottom at z = {d.qpos[2] - r:.3f} m"
        off = np.hypot(d.qpos[0] - 0.007, d.qpos[1] - 0.003)
        assert off < r, f"it left its crater: {off:.3f} m sideways"


@pytest.mark.xfail(strict=True, reason=(
    "the shadow contact pushes a column's mass that enters the rock's vertical projection "
    "above it back out sideways (or down), but the column's confinement pushes it in: "
    "after the rebound, as the rock sinks back (0.58-0.80 s), up to 5 masses lie up to "
    "11 mm (half a cell) inside its radius and 5-10 cm above its top; the rock stays in "
    "its crater (the test above)"))
def test_fast_rock_off_a_node_never_lies_under_the_soil():
    """The rock of the test above: no surface mass whose (x, y) lies more
    than half a cell inside the rock's radius (the rim is resolved to a
    cell; the masses' own positions, not their nodes': a column pushed out
    of the radius no longer overlaps it) is more than a cell above the
    rock's top (the soil of a column is all between its substratum and its
    surface mass)."""
    m, d, soil = _thrown_rock(0.007, 0.003)
    car = soil.carpet
    X, Y = np.meshgrid(car.model.x, car.model.y)
    r = 0.05
    for _ in range(40):
        soil.step(10)
        u = car.state.u
        px, py = X + u[0, -1], Y + u[1, -1]
        over = np.hypot(px - d.qpos[0], py - d.qpos[1]) < r - 0.5 * car.model.dx
        if over.any():
            gap = car.surface()[over].max() - (d.qpos[2] + r)
            assert gap <= car.model.dx, f"the rock lies {gap:.3f} m under the soil"


def test_soil_energy_check_raises_on_an_injected_energy_source():
    """The passive-soil check sees the soil's side too: rover4 parked on dry
    sand passes it (the soil holds less energy than the rover's weight did
    work on it), then a block of 10 x 10 surface masses given, from nowhere,
    twice the kinetic energy the check allows (the bodies' work on the soil
    plus the limit) makes the next check raise, naming the soil's energy
    and the fastest mass."""
    m, d, make = _rover4()
    soil = make()
    soil.step(200)
    soil.check_soil_energy()                      # a parked rover: balanced
    st = soil.carpet.state
    allowed = -soil.soil_work + soil.work_limit
    kick = math.sqrt(2.0 * 2.0 * allowed / (100 * soil.carpet.model.node_mass))   # [m/s]
    st.vel[0, -1, 5:15, 5:15] = kick
    with pytest.raises(SoilDivergenceError, match=r"soil's energy grew .* row 5, col 5"):
        soil.check_soil_energy()
    # and stepping runs the check by itself (the block is far from the rover,
    # asleep: its energy stays)
    soil.reset()
    soil.step(10)
    st.vel[0, -1, 5:15, 5:15] = kick
    with pytest.raises(SoilDivergenceError, match="energy from nowhere in the soil"):
        soil.step(int(1.1 * coupler.ENERGY_CHECK_PERIOD / DT))
