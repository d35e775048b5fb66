"""MuJoCo co-simulation: contract and first phenomena (more in later work)."""
import math

import mujoco
import numpy as np
import pytest

from mjsoil.vehicles import rovers
from mjsoil.soil import terrain
from mjsoil.cosim.coupler import attach

BALL = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="ball" pos="0 0 0.1">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.1" mass="20"/>
    </body>
  </worldbody>
</mujoco>
"""


# a small car: a box chassis on four sphere wheels (hinged about y, so a push
# along y slides them), Coulomb friction as the soil's contact friction
CAR = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast"/>
  <default><geom friction="0.8 0.005 0.0001"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="chassis" pos="0 0 0.14">
      <freejoint/>
      <geom name="chassis" type="box" size="0.25 0.15 0.04" mass="17"/>
      <body pos=" 0.2  0.18 -0.06"><joint axis="0 1 0"/><geom type="sphere" size="0.08" mass="2"/></body>
      <body pos=" 0.2 -0.18 -0.06"><joint axis="0 1 0"/><geom type="sphere" size="0.08" mass="2"/></body>
      <body pos="-0.2  0.18 -0.06"><joint axis="0 1 0"/><geom type="sphere" size="0.08" mass="2"/></body>
      <body pos="-0.2 -0.18 -0.06"><joint axis="0 1 0"/><geom type="sphere" size="0.08" mass="2"/></body>
    </body>
  </worldbody>
</mujoco>
"""


def _car(soil_on=True, **kw):
    m = mujoco.MjModel.from_xml_string(CAR)
    d = mujoco.MjData(m)
    soil = attach(m, d, extent=(-0.5, 0.5, -0.5, 3.5), **kw) if soil_on else None
    return m, d, soil


def _ball(**kw):
    m = mujoco.MjModel.from_xml_string(BALL)
    d = mujoco.MjData(m)
    return m, d, attach(m, d, extent=(-0.5, 0.5, -0.5, 0.5), **kw)


def test_ball_sinks_settles_and_floor_is_replaced():
    m, d, soil = _ball(preset="dry_sand")
    assert soil.report["floor_disabled"] == ["floor"]
    zs = []
    # 8 s: the dropped ball rings on the soil's elastic stiffness for ~4 s
    # (within 6 % of its weight at 2 s, 1 % at 3.2 s, 0.01 % from 6 s on): the
    # columns under it stay there (confined) instead of sliding out
    # sideways, which damped it, and the anchors' damping is sized for the
    # soil's masses, not for a 20 kg body on them
    for _ in range(20):
        soil.step(200)
        zs.append(d.qpos[2])
    # sinks below the rest contact height (0.1 m) and settles
    assert zs[-1] < 0.1 - 0.005
    assert abs(zs[-1] - zs[-2]) < 2e-4
    assert np.isfinite(d.qpos).all()
    # the soil carries the weight
    w = soil.body_wrench("ball")
    assert w[2] == pytest.approx(20 * 9.81, rel=1e-4)     # at rest: exact (measured 4e-7)


def test_action_reaction_exact():
    m, d, soil = _ball(preset="lete_sand")
    for _ in range(50):
        soil.step()
        # the force on the soil equals minus the force on the bodies
        total_body = soil.wrench_body[:, :3].sum(axis=0)
        assert np.allclose(total_body, -soil.soil_force, rtol=1e-12, atol=1e-9)


def test_rock_at_surface_only_the_contact_yields():
    """On zero soil depth (rock at the surface) the ball sinks only by the
    contact's own penalty: a sphere pressing a bed of points of stiffness
    k_n per area carries k_n π R δ², so δ = sqrt(W / (π R k_n))."""
    m, d, soil = _ball(preset="dry_sand", terrain=terrain.flat(depth=0.0))
    soil.step(500)
    delta = 0.1 - d.qpos[2]
    predicted = math.sqrt(20 * 9.81 / (math.pi * 0.1 * soil.kn))
    # the bed of points converges to it with the cell: measured +4.9 % at 2 cm,
    # +3.7 % at 1 cm, +1.2 % at 5 mm (the contact patch is about one cell wide)
    assert delta == pytest.approx(predicted, rel=0.1)
    assert soil.carpet.sinkage().max() == 0.0          # the rock did not move


def test_rover_parks_and_stays():
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", extent=(-1.0, 1.0, -0.8, 0.8))
    soil.step(750)
    x1 = d.qpos[:3].copy()
    soil.step(500)
    assert np.linalg.norm(d.qpos[:3] - x1) < 2e-3
    assert soil.carpet.sinkage().max() > 0.005


def test_bad_input():
    m = mujoco.MjModel.from_xml_string(BALL.replace('integrator="implicitfast"', 'integrator="RK4"'))
    with pytest.raises(ValueError, match="RK4"):
        attach(m, mujoco.MjData(m))
    m = mujoco.MjModel.from_xml_string(BALL)
    with pytest.raises(ValueError, match="no geom"):
        attach(m, mujoco.MjData(m), geoms="wheel*")
    with pytest.raises(ValueError, match="does not lie under"):
        attach(m, mujoco.MjData(m), extent=(5, 6, 5, 6))
    with pytest.raises(ValueError, match="unknown soil preset"):
        attach(m, mujoco.MjData(m), preset="quicksand")


def test_grid_too_big_under_a_car_is_a_fast_value_error(owned_bytes):
    """cell = 10 um under the car (its footprint plus 2 m around: ~2e11
    masses, ~1e5 GiB) is refused in well under a second, naming the grid, the
    memory it needs and the memory allowed; the cell it says fits does fit.
    The count includes the coupler's own per-node arrays."""
    import re
    import time
    from mjsoil.cosim.coupler import BYTES_PER_CELL
    from mjsoil.soil.carpet import carpet_bytes, check_grid_size
    m = mujoco.MjModel.from_xml_string(CAR)
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="too big for this machine") as e:
        attach(m, d, cell=1e-5)
    assert time.perf_counter() - t0 < 1.0
    msg = str(e.value)
    g = re.search(r"extent \(([^)]*)\) is (\d+) x (\d+) x 1 layer\(s\) = ([\d.e+]+) soil "
                  r"masses, needing ([\d.e+]+) GiB .* allowed ([\d.e+]+) GiB .* What fits: "
                  r"cell >= ([\d.e+-]+) m", msg)
    assert g, msg
    ext = tuple(float(a) for a in g.group(1).split(","))
    ny, nx = int(g.group(2)), int(g.group(3))
    assert ny == pytest.approx((ext[3] - ext[2]) / 1e-5 + 1, abs=1)
    assert nx == pytest.approx((ext[1] - ext[0]) / 1e-5 + 1, abs=1)
    assert float(g.group(4)) == pytest.approx(ny * nx, rel=1e-3) and ny * nx > 1e10
    need = carpet_bytes(1, ny, nx) + BYTES_PER_CELL * ny * nx
    assert float(g.group(5)) == pytest.approx(need / 2 ** 30, rel=1e-3)
    assert check_grid_size(ext, float(g.group(7)), extra_per_cell=BYTES_PER_CELL)
    # a normal grid: attached as before, and the coupler's count is its arrays
    for layers in (1, 2):
        soil = attach(m, mujoco.MjData(m), extent=(-0.5, 0.5, -0.5, 3.5), layers=layers)
        cm = soil.carpet.model
        assert (cm.ny, cm.nx) == (201, 51)
        seen = set()
        owned_bytes(soil.carpet, seen)
        cells = [a for a in vars(soil).values() if isinstance(a, np.ndarray)
                 and a.shape[-2:] == (cm.ny, cm.nx) and a.flags.owndata and id(a) not in seen]
        assert sum(a.nbytes for a in cells) == BYTES_PER_CELL * cm.ny * cm.nx


def test_time_step_changed_after_attach_is_an_error():
    m, d, soil = _ball()
    soil.step(2)
    m.opt.timestep = 0.004
    with pytest.raises(ValueError, match="timestep changed"):
        soil.step(1)


def test_compiled_steps_equal_python_steps(monkeypatch):
    """soil.step(n) runs MuJoCo from numba; the Python fallback (one step at
    a time through the bindings) gives the same trajectory, bit for bit."""
    import mjsoil.cosim._mjc as mjc
    runs = []
    for available in (True, False):
        monkeypatch.setattr(mjc, "AVAILABLE", available)
        m = rovers.load_model("rover4", floor=False)
        d = mujoco.MjData(m)
        soil = attach(m, d, extent=(-0.8, 1.2, -0.8, 0.8))
        d.ctrl[:] = 0.5
        soil.step(300)
        assert soil.timers.steps == 300 and soil.timers.carpet > 0.0
        assert soil.carpet.state.time == pytest.approx(300 * m.opt.timestep, rel=1e-12)
        runs.append((d.qpos.copy(), soil.carpet.surface().copy(), soil.soil_work, soil.motor_work))
    (q1, s1, w1, e1), (q2, s2, w2, e2) = runs
    assert np.array_equal(q1, q2) and np.array_equal(s1, s2)
    assert w1 == w2 and e1 == e2 and e1 > 0.0


def test_actuator_work_is_the_power_integrated_per_step():
    m = rovers.load_model("rover4", floor=False)
    d = mujoco.MjData(m)
    soil = attach(m, d, extent=(-0.8, 1.2, -0.8, 0.8))
    d.ctrl[:] = 0.7
    pos = np.zeros(m.nu)
    net = np.zeros(m.nu)
    for _ in range(200):
        soil.step(1)
        p = d.actuator_force * d.actuator_velocity * m.opt.timestep
        net += p
        pos += np.maximum(p, 0.0)
    w = soil.actuator_work
    assert np.allclose(w[0], pos, rtol=1e-12, atol=1e-12) and np.allclose(w[1], net, rtol=1e-12)
    assert pos.sum() > 1.0 and soil.motor_work == pytest.approx(pos.sum(), rel=1e-12)


def test_margin_fixed_or_following_the_soil():
    """margin_cells: an int is a fixed margin, the same as (m, m) bit for
    bit; (fewest, most) lets each side of a domain grow while the soil on it
    moves: a ball dropped on the soil makes it ring past the fewest cells,
    so the domain grows beyond them, and never past the most."""
    m, d, soil = _ball()
    with pytest.raises(ValueError, match="margin_cells"):
        attach(m, d, margin_cells=(4, 2))
    with pytest.raises(ValueError, match="margin_cells"):
        attach(m, d, margin_cells=(1, 2, 3))
    runs = []
    for mc in (3, (3, 3), (1, 6)):
        m, d, soil = _ball(margin_cells=mc)
        d.qvel[2] = -1.0                         # a drop: the soil around rings
        widest = 0
        for _ in range(100):
            soil.step(1)
            box = soil._cbox[0]
            j0, j1, i0, i1 = soil._gdom[0, :4]
            if box[1] > box[0]:
                widest = max(widest, box[0] - j0, j1 - box[1], box[2] - i0, i1 - box[3])
        runs.append((d.qpos.copy(), soil.carpet.surface().copy(), widest))
    (q1, s1, w1), (q2, s2, w2), (_, _, w3) = runs
    assert np.array_equal(q1, q2) and np.array_equal(s1, s2) and w1 == w2 == 3
    assert 1 < w3 <= 6


def test_user_push_acts_with_the_soil():
    """A user's own xfrc_applied (a viewer perturbation, a push) acts
    together with the soil's wrench: 300 N sideways on the parked car's
    chassis for 1 s slides it on the soil as on the rigid plane, less what
    the soil's sinkage adds to Coulomb friction, and never farther than the
    free body's F/m t^2/2; the user's value reads back unchanged after every
    call, and the soil's work (passive: it only takes energy) counts the
    soil's wrench alone, not the push's ~+400 J."""
    F, seconds = 300.0, 1.0
    moved = {}
    for soil_on in (True, False):
        m, d, soil = _car(soil_on)
        step = soil.step if soil_on else (lambda n=1: mujoco.mj_step(m, d, n))
        step(150)                                   # parks: the wheels settle
        b = m.body("chassis").id
        y0 = d.qpos[1]
        d.xfrc_applied[b, 1] = F
        user = d.xfrc_applied.copy()
        for k in range(int(round(seconds / m.opt.timestep)) // 10):
            if k % 2:
                step(10)                            # one compiled call
            else:
                for _ in range(10):
                    step()                          # one call per step
            assert np.array_equal(d.xfrc_applied, user)
        moved[soil_on] = d.qpos[1] - y0
        assert abs(d.qpos[0]) < 1e-3 * moved[soil_on]       # along the push only
        if soil_on:
            assert soil.soil_work < 0.0
            assert soil.wrench_body[b + 1, 1] < 0.0         # the soil resists the slide
    free = F / float(m.body_subtreemass[1]) * seconds ** 2 / 2
    assert 0.1 < moved[True] < moved[False] < free
    assert moved[True] > 0.4 * moved[False]


def test_user_wrench_is_read_back_exactly_and_paths_agree(monkeypatch):
    """What is in xfrc_applied when step() is called is the user's: a
    changed push (force and torque) acts from that call on and reads back
    exactly; step(n), step() x n and the Python fallback (MuJoCo called
    from Python) give the same trajectory bit for bit."""
    import mjsoil.cosim._mjc as mjc
    pushes = [np.array([0.0, 120.0, 0.0, 0.0, 0.0, 0.0]),
              np.array([-40.0, 60.0, 5.0, 1.5, -2.0, 3.0])]
    runs = []
    for available, per_step in ((True, False), (True, True), (False, False)):
        monkeypatch.setattr(mjc, "AVAILABLE", available)
        m, d, soil = _car()
        soil.step(100)
        b = m.body("chassis").id
        for push in pushes:
            d.xfrc_applied[b] = push
            d.xfrc_applied[b + 1, 2] = -10.0                 # on a wheel too
            user = d.xfrc_applied.copy()
            if per_step:
                for _ in range(100):
                    soil.step()
            else:
                soil.step(100)
            assert np.array_equal(d.xfrc_applied, user)
        runs.append((d.qpos.copy(), soil.carpet.surface().copy(), soil.soil_work))
    for q, s, w in runs[1:]:
        assert np.array_equal(q, runs[0][0]) and np.array_equal(s, runs[0][1]) and w == runs[0][2]
    assert runs[0][0][1] > 0.005                             # the pushes moved it


def test_user_push_with_the_refinement_surface():
    """With the refinement surface on (each step through Python), the push
    acts and reads back the same way."""
    ys = []
    for push in (0.0, 300.0):
        m, d, soil = _car(refinement=True)
        soil.step(100)
        b = m.body("chassis").id
        y0 = d.qpos[1]
        d.xfrc_applied[b, 1] = push
        user = d.xfrc_applied.copy()
        for _ in range(5):
            soil.step(20)
            assert np.array_equal(d.xfrc_applied, user)
        ys.append(d.qpos[1] - y0)
        assert soil.soil_work < 0.0
    assert ys[1] - ys[0] > 0.02


@pytest.mark.parametrize("gravity, fix, angle", [
    ((-9.81 * math.sin(math.radians(10)), 0.0, -9.81 * math.cos(math.radians(10))),
     "terrain='slope:10'", "tilts 10 deg"),
    ((0.0, -9.81 * math.sin(math.radians(15)), -9.81 * math.cos(math.radians(15))),
     "slope(15, azimuth_deg=90)", "tilts 15 deg"),
])
def test_tilted_gravity_names_the_equivalent_slope(gravity, fix, angle):
    """Tilted gravity (a MuJoCo way to make a slope) is refused, and the error
    gives the same scene the soil can model: gravity along -z of the same
    magnitude on a terrain inclined by the tilt, rising against gravity's
    horizontal pull."""
    m = mujoco.MjModel.from_xml_string(BALL)
    m.opt.gravity[:] = gravity
    with pytest.raises(ValueError, match="gravity") as e:
        attach(m, mujoco.MjData(m))
    msg = str(e.value)
    assert fix in msg and angle in msg and "(0, 0, -9.81)" in msg
    # the named terrain is valid and rises where gravity's pull points away from
    from mjsoil.soil import terrain as T
    t = T.get("slope:10") if "slope:10" in fix else T.slope(15, azimuth_deg=90)
    pull = np.array(gravity[:2])
    assert t.surface(*(-pull)) > t.surface(*pull)
    for g in ((0.0, 0.0, 0.0), (0.0, 0.0, 9.81)):
        m.opt.gravity[:] = g
        with pytest.raises(ValueError, match="pointing down"):
            attach(m, mujoco.MjData(m))


def test_user_wrench_reads_back_when_a_step_fails(tmp_path, monkeypatch):
    """A run stopped by an error leaves the user's xfrc_applied, not the
    soil's wrench."""
    from mjsoil.soil.carpet import SoilDivergenceError
    monkeypatch.chdir(tmp_path)          # MuJoCo's warning goes to ./MUJOCO_LOG.TXT
    m, d, soil = _car()
    soil.step(50)
    d.xfrc_applied[1] = (0.0, 50.0, 0.0, 0.0, 0.0, 1.0)
    user = d.xfrc_applied.copy()
    d.qvel[2] = np.nan
    with pytest.raises(SoilDivergenceError, match="MuJoCo state diverged"):
        soil.step(10)
    assert np.array_equal(d.xfrc_applied, user)


@pytest.mark.parametrize("geom, centre, area", [
    # a box 0.1 m x 0.06 m, its edges on node lines (11 x 7 nodes on or
    # inside it) or midway between them (10 x 6)
    ('<geom type="box" size="0.05 0.03 0.02"/>', (0.0, 0.0), 0.1 * 0.06),
    ('<geom type="box" size="0.05 0.03 0.02"/>', (0.005, 0.005), 0.1 * 0.06),
    # a wheel (axis along y) 0.1 m wide, its flat sides on node lines
    ('<geom type="cylinder" size="0.25 0.05" euler="90 0 0"/>', (0.0, 0.0), None),
])
def test_a_body_pressed_in_stands_on_its_footprint(geom, centre, area):
    """Pressed into the soil (box 1 mm, wheel 5 mm), a body stands on its
    footprint's true number of nodes, all pressed by its bottom or tread:
    of the nodes on its straight edges' node lines it keeps those of the
    faces looking to -x and -y and leaves the others (the half-open rule),
    instead of losing every such line to the side faces' sideways normals
    (9 of 10 lines). Nodes in contact / (b L / A_cell), exact; the wheel's
    10 lines of tread across every column it touches."""
    zc = 0.25 - 0.005 if "cylinder" in geom else 0.02 - 0.001
    xml = f"""<mujoco><option timestep="0.002"/><worldbody>
      <body pos="{centre[0]} {centre[1]} {zc}"><joint type="slide" axis="0 0 1"/>
        {geom}<inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/></body>
      </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", cell=0.01, extent=(-0.3, 0.3, -0.2, 0.2))
    soil.step()
    k = soil.carpet.contact["k"] / (soil.kn * soil.carpet.model.cell_area)
    assert set(np.unique(k)) == {0.0, 1.0}
    assert np.all(soil.carpet.contact["n"][2][k > 0] < -0.9)    # pressed down, none sideways
    if area is not None:
        assert k.sum() == pytest.approx(area / soil.carpet.model.cell_area, rel=1e-12)
    else:
        cols = k.sum(axis=0)                     # across the tread, per column along x
        cols = cols[cols > 0]
        assert len(cols) >= 7
        assert np.all(cols == 10.0)


def _rot(a, b, c):
    """A row-major rotation (world = R local) from three angles [rad]."""
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rx = np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return (rz @ ry @ rx).ravel()


@pytest.mark.parametrize("gtype, size", [(2, (0.05, 0, 0)), (3, (0.03, 0.06, 0)),
                                         (4, (0.03, 0.05, 0.08)), (5, (0.04, 0.02, 0)),
                                         (6, (0.05, 0.03, 0.02))])
def test_shadow_exit_is_the_distance_to_the_projections_edge(gtype, size):
    """The coupler's shadow contact leaves a body's vertical projection by
    its shortest horizontal way: checked against an independent one, the
    distance to the edge along 720 rays, each found by bisection on where
    the vertical line stops meeting the body (geometry.vertical_chord,
    itself checked against the signed distance along the line)."""
    from mjsoil import geometry as G
    from mjsoil.cosim.coupler import _shadow_exit
    rng = np.random.default_rng(7)
    pos = np.zeros(3)
    for _ in range(4):
        mat = _rot(*rng.uniform(0, math.pi, 3))
        s = np.asarray(size, float)

        def inside(x, y):
            return G.bottom_z(gtype, s, pos, mat, x, y) < math.inf

        k = 0
        while k < 3:
            x, y = rng.uniform(-0.06, 0.06, 2)
            if not inside(x, y):
                continue
            k += 1
            # the chord against the signed distance along the vertical line
            lo, hi = G.vertical_chord(gtype, *s, *pos, *mat, x, y)
            zs = np.linspace(-0.2, 0.2, 4001)
            d = np.array([G.sdf_world(gtype, s, pos, mat, x, y, z)[0] for z in zs])
            inn = zs[d < 0]
            if inn.size:
                assert lo == pytest.approx(inn.min(), abs=2e-4)
                assert hi == pytest.approx(inn.max(), abs=2e-4)
            best = math.inf
            for a in np.linspace(0, 2 * math.pi, 720, endpoint=False):
                c, sn = math.cos(a), math.sin(a)
                t0, t1 = 0.0, 0.5
                for _ in range(50):
                    tm = 0.5 * (t0 + t1)
                    if inside(x + tm * c, y + tm * sn):
                        t0 = tm
                    else:
                        t1 = tm
                best = min(best, t0)
            dh, ex, ey = _shadow_exit(gtype, *s, *mat[:6], x, y)
            # 720 rays: the sampled minimum overshoots by at most ~r (0.5 deg)^2 / 2
            assert dh == pytest.approx(best, abs=1e-5 + 5e-6), (gtype, x, y)
            assert not inside(x + (dh + 1e-6) * ex, y + (dh + 1e-6) * ey)
