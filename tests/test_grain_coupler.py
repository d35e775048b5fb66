"""MuJoCo bodies on an agglomerate (mjsoil.cosim.grain_coupler): exact
action–reaction with torque for every primitive geom, the user's
xfrc_applied added and read back unchanged, clear errors; a wheel and a box
resting on a bed laid by ``mjsoil.attach(kind="grains")``, momentum of grains
+ body balanced to round-off; and the ball experiment's regimes (§4.2)."""
import mujoco
import numpy as np
import pytest

from mjsoil.cosim.grain_coupler import GrainCoupling
from mjsoil.grains import Agglomerate
from mjsoil.grains.presets import get

BALL = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 0" integrator="{integ}"/>
  <worldbody>
    <body name="ball" pos="{x} 0 {z}">
      <joint name="bx" type="slide" axis="1 0 0"/>
      <joint name="bz" type="slide" axis="0 0 1"/>
      <joint name="by" type="hinge" axis="0 1 0"/>
      <geom name="ball" type="sphere" size="0.01" pos="{off} 0 0" mass="0.02"/>
      <geom name="box" type="box" size="0.002 0.002 0.002" pos="0 0 0.03" mass="0.001"/>
    </body>
  </worldbody>
</mujoco>
"""


def _bed(dims=2):
    kinds, fr = get("agglomerate_2b")
    ext = (0.0, 0.06) if dims == 2 else (0.0, 0.04, 0.0, 0.04)
    return Agglomerate.bed(kinds, fractions=fr, dims=dims, extent=ext, depth=0.016)


def _model(ag, z, dt=None, off=0.004, integ="implicitfast"):
    dt = 0.9 * ag.stable_dt(extra_stiffness=ag.kinds[0].stiffness) if dt is None else dt
    m = mujoco.MjModel.from_xml_string(BALL.format(dt=dt, x=0.03 - off, z=z, off=off, integ=integ))
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("dims", [2, 3])
def test_action_reaction_exact_with_torque(dims):
    ag = _bed(dims)
    top = ag.pos[:, -1].max() + ag.rad.max()
    m, d = _model(ag, top + 0.0085)                 # the ball presses into the top grains
    d.qvel[:] = [0.05, -0.1, 3.0]                   # sliding and spinning: friction acts
    cp = GrainCoupling(m, d, ag, geoms=["ball"])
    mujoco.mj_step1(m, d)
    cp.contact_forces()
    b = m.body("ball").id
    assert cp.contacts >= 2
    on = np.flatnonzero(np.any(ag.f_ext != 0.0, axis=1))
    f3 = np.zeros((len(on), 3))
    f3[:, [0, 2] if dims == 2 else [0, 1, 2]] = ag.f_ext[on]
    # forces: the grains' and the ball's sum to zero
    np.testing.assert_allclose(cp.wrench[b, :3], -f3.sum(0), atol=1e-12 * np.abs(f3).max())
    # torque about xipos: each reaction acts at the sphere's surface point toward its grain
    c = d.geom_xpos[m.geom("ball").id]
    g3 = np.zeros((len(on), 3))
    g3[:, [0, 2] if dims == 2 else [0, 1, 2]] = ag.pos[on]
    if dims == 2:
        g3[:, 1] = c[1]
    nrm = (g3 - c) / np.linalg.norm(g3 - c, axis=1)[:, None]
    point = c + 0.01 * nrm
    tau = np.cross(point - d.xipos[b], -f3).sum(0)
    np.testing.assert_allclose(cp.wrench[b, 3:], tau, atol=1e-12 * np.abs(f3).max())
    assert np.abs(cp.wrench[b, 3:]).max() > 0.0     # the offset sphere does feel a torque
    assert np.all(cp.wrench[:b] == 0.0)


def test_user_xfrc_is_added_and_read_back_unchanged():
    ag = _bed()
    top = ag.pos[:, -1].max() + ag.rad.max()
    m, d = _model(ag, top + 0.0095)
    cp = GrainCoupling(m, d, ag)
    b = m.body("ball").id
    user = np.array([0.01, 0.0, -0.3, 0.0, 0.0, 0.0])
    d.xfrc_applied[b] = user
    d0 = mujoco.MjData(m)
    d0.qpos[:] = d.qpos
    mujoco.mj_forward(m, d0)
    cp.step(1)
    np.testing.assert_array_equal(d.xfrc_applied[b], user)
    # from rest, one step changes the velocity by dt M^-1 J^T (user + soil wrench at xipos)
    total = user + cp.wrench[b]
    qfrc = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d0, total[:3].copy(), total[3:].copy(), d0.xipos[b].copy(), b, qfrc)
    dv = np.zeros(m.nv)
    mujoco.mj_solveM(m, d0, dv.reshape(1, -1), (qfrc * m.opt.timestep).reshape(1, -1))
    np.testing.assert_allclose(d.qvel, dv, rtol=1e-9, atol=1e-15)
    assert abs(cp.wrench[b, 2]) > 0.0
    cp.step(5)
    np.testing.assert_array_equal(d.xfrc_applied[b], user)


def test_errors_are_clear():
    ag = _bed()
    m, d = _model(ag, 0.05)
    # every primitive geom touches the grains (the box too); a plane does not
    mp = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom name="p" type="plane" '
                                        'size="1 1 1"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="geom 'p' is a mjGEOM_PLANE: only primitive"):
        GrainCoupling(mp, mujoco.MjData(mp), ag, geoms=["p"])
    with pytest.raises(ValueError, match="stability bound"):
        GrainCoupling(*_model(ag, 0.05, dt=1e-2), ag)
    with pytest.raises(ValueError, match="RK4"):
        GrainCoupling(*_model(ag, 0.05, integ="RK4"), ag)
    with pytest.raises(ValueError, match="stiffness = -1"):
        GrainCoupling(m, d, ag, stiffness=-1.0)


@pytest.mark.slow
def test_ball_regimes_on_the_one_cohesion_agglomerate():
    """§4.2 on Fig. 2b: a light ball is carried elastically (no dent), a heavy
    one goes through."""
    from mjsoil.tools import balltest
    ag = balltest.settled_bed("agglomerate_2b")
    light = balltest.load_test(ag, 0.05)
    heavy = balltest.load_test(ag, 3.0)
    assert light["regime"] == "elastic" and light["penetration"] > 0.0
    assert abs(light["residual"]) < 0.1 * light["penetration"]
    assert heavy["regime"] == "sinking"


def test_balltest_cli_rejects_an_unknown_agglomerate(tmp_path, capsys):
    from mjsoil.tools.cli import main
    assert main(["balltest", "--presets", "mud", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown agglomerate 'mud'" in err and "agglomerate_2b" in err
    assert main(["balltest", "--loads", "-1", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_balltest_cli_writes_its_files(tmp_path, capsys):
    from mjsoil.tools.cli import main
    assert main(["balltest", "--presets", "agglomerate_3", "--loads", "0.05",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for name in ("balltest.json", "balltest_penetration.png", "balltest_unloading.png",
                 "agglomerates.md"):
        assert f"wrote {tmp_path / name}" in out and (tmp_path / name).stat().st_size > 0


# --- every primitive geom, and the bed of mjsoil.attach(kind="grains") -----------------

from mjsoil import geometry as G  # noqa: E402

SHAPES = {
    "sphere": '<geom name="g" type="sphere" size="0.012" mass="{m}"/>',
    "capsule": '<geom name="g" type="capsule" size="0.008 0.01" euler="0 80 0" mass="{m}"/>',
    "ellipsoid": '<geom name="g" type="ellipsoid" size="0.015 0.01 0.008" euler="10 20 0" mass="{m}"/>',
    "cylinder": '<geom name="g" type="cylinder" size="0.02 0.01" euler="90 0 0" mass="{m}"/>',
    "box": '<geom name="g" type="box" size="0.015 0.012 0.008" euler="0 15 5" mass="{m}"/>',
}
FREE = """<mujoco><option timestep="{dt}" gravity="0 0 {g}"/>
<worldbody><geom name="floor" type="plane" size="1 1 0.1"/>
<body name="b" pos="0.002 0.001 0.03"><freejoint/>{geom}</body></worldbody></mujoco>"""


def _free(shape, mass, dt=5e-5, g=-9.81):
    m = mujoco.MjModel.from_xml_string(FREE.format(dt=dt, g=g, geom=SHAPES[shape].format(m=mass)))
    return m, mujoco.MjData(m)


def _world_points(ag, y):
    p = np.zeros((ag.n, 3))
    p[:, [0, 2] if ag.dims == 2 else [0, 1, 2]] = ag.pos
    if ag.dims == 2:
        p[:, 1] = y
    return p


def _gap(m, d, ag):
    """Least clearance [m] between the geom's surface and a grain's surface."""
    mujoco.mj_forward(m, d)
    g = m.geom("g").id
    dist, _ = G.sdf_points(m.geom_type[g], m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g],
                           _world_points(ag, d.geom_xpos[g, 1]))
    return float((dist - ag.rad).min())


def _put_on_bed(m, d, ag):
    """Lower the free body until its surface just touches the highest grain."""
    for _ in range(6):
        d.qpos[2] -= _gap(m, d, ag)
    mujoco.mj_forward(m, d)


@pytest.mark.parametrize("stick", [False, True])
@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("dims", [2, 3])
def test_every_primitive_pushes_grains_with_exact_reaction(shape, dims, stick):
    """Each grain inside a geom's reach gets the thresholded collision along
    the signed distance's normal, and the body the exact opposite at the
    surface point p - d n: a NumPy reference from geometry.sdf_points. The
    tangential force: viscous capped at mu f, or (``stick``) the stick-slip
    spring's first step from rest, (kt h + gt) v_t capped at mu f."""
    ag = _bed(dims)
    m, d = _free(shape, 0.01)
    _put_on_bed(m, d, ag)
    d.qpos[2] -= 0.003                                # 3 mm into the top grains
    d.qvel[:] = [0.05, -0.02, -0.1, 1.0, -2.0, 3.0]   # sliding and spinning: friction acts
    kt = 0.3 * ag.kinds[0].stiffness if stick else 0.0
    cp = GrainCoupling(m, d, ag, geoms=["g"], tangential_stiffness=kt)
    mujoco.mj_step1(m, d)
    cp.contact_forces()
    g, b = m.geom("g").id, m.body("b").id
    ax = [0, 2] if dims == 2 else [0, 1, 2]
    P = _world_points(ag, d.geom_xpos[g, 1])
    dist, nrm = G.sdf_points(m.geom_type[g], m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g], P)
    c = P - dist[:, None] * nrm
    vel6 = np.zeros(6)
    ref = np.zeros((ag.n, 3))
    for i in np.flatnonzero(dist < ag.rad):
        # velocity of the body's point c: v_com + w x (c - com)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel6, 0)
        vs = vel6[3:] + np.cross(vel6[:3], c[i] - d.xipos[b])
        u = np.zeros(3)
        u[ax] = ag.vel[i]
        if dims == 2:
            u[1] = vs[1]
        rel = u - vs
        vn = rel @ nrm[i]
        f = max(0.0, cp.k * (ag.rad[i] - dist[i]) - cp.z * vn)
        if f <= 0.0:
            continue
        t = rel - vn * nrm[i]
        if dims == 2:
            t[1] = 0.0
        vt = np.linalg.norm(t)
        ft = min((cp.kt * m.opt.timestep + cp.gt) * vt, cp.mu * f)
        ref[i] = f * nrm[i] - (ft * t / vt if vt > 0 else 0.0)
        if dims == 2:
            ref[i, 1] = 0.0
    on = np.flatnonzero(np.any(ref != 0.0, axis=1))
    assert cp.contacts == len(on) >= 2
    scale = np.abs(ref).max()
    np.testing.assert_allclose(ag.f_ext, ref[:, ax], atol=1e-9 * scale)
    # the body: exactly the opposite force, acting at the surface points
    np.testing.assert_allclose(cp.wrench[b, :3], -ref.sum(0), atol=1e-9 * scale)
    tau = np.cross(c[on] - d.xipos[b], -ref[on]).sum(0)
    np.testing.assert_allclose(cp.wrench[b, 3:], tau, atol=1e-9 * scale)
    # action-reaction exact to round-off in the kernel's own numbers
    f3 = np.zeros((ag.n, 3))
    f3[:, ax] = ag.f_ext
    np.testing.assert_allclose(cp.wrench[b, :3] + f3.sum(0), 0.0, atol=1e-13 * scale * ag.n)


def _attach(shape, mass, dims, preset="sand"):
    import mjsoil
    m, d = _free(shape, mass)
    ext = (-0.04, 0.04) if dims == 2 else (-0.035, 0.035, -0.025, 0.025)
    soil = mjsoil.attach(m, d, kind="grains", preset=preset, depth=0.02, extent=ext, dims=dims)
    return m, d, soil


@pytest.mark.parametrize("dims,shape,mass", [(2, "cylinder", 0.005), (3, "cylinder", 0.05),
                                             (3, "box", 0.05)])
def test_wheel_and_box_rest_on_the_grain_bed(dims, shape, mass):
    """Loaded quasi-statically (the user's support force, through
    xfrc_applied, taken away over 0.2 s, then 0.15 s to settle), the body
    comes to rest on the bed: the grains carry its weight, the floor carries
    grains and body, nothing moves; the user's xfrc reads back unchanged."""
    m, d, soil = _attach(shape, mass, dims)
    ag = soil.soil
    assert soil.report["kind"] == "grains" and soil.report["floor_disabled"] == ["floor"]
    assert m.geom("floor").contype == 0                 # the bed is the ground
    _put_on_bed(m, d, ag)
    b, dt, W = m.body("b").id, m.opt.timestep, mass * 9.81
    t_off, t_rest = 0.2, 0.15
    n = int(round((t_off + t_rest) / dt))
    fz = np.zeros(n)
    for s in range(n):
        user = np.array([0.0, 0.0, W * max(0.0, 1.0 - s * dt / t_off), 0.0, 0.0, 0.0])
        d.xfrc_applied[b] = user
        soil.step(1)
        np.testing.assert_array_equal(d.xfrc_applied[b], user)
        fz[s] = soil.wrench[b, 2]
    last = fz[-int(0.05 / dt):]
    # a residual oscillation of the contact: its mean over 50 ms is the weight
    assert abs(last.mean() / W - 1.0) < 0.01, last.mean() / W
    # at rest vertically; a box rests, a wheel may still roll slowly toward a
    # hollow of the bumpy bed (the body-grain friction is viscous: no stiction)
    assert abs(d.qvel[2]) < 1e-3
    assert np.linalg.norm(d.qvel[:3]) < (2e-3 if shape == "box" else 2e-2)
    assert soil.contacts >= 1
    # the soil rests too, and its floor carries grains and body
    assert np.abs(ag.vel).max() < 5e-3
    total = ag.mass.sum() * 9.81 + W
    assert abs(-ag.wall_force[-1] / total - 1.0) < 0.01
    assert np.abs(ag.wall_force[:-1]).max() < 0.01 * total
    # it sank less than a grain: the bed carries it (no grain passes under it)
    assert soil.height(0.0, *(() if dims == 2 else (0.0,)))[0] < d.geom_xpos[m.geom("g").id, 2]


@pytest.mark.parametrize("dims", [2, 3])
def test_momentum_of_grains_and_body_balances_to_round_off(dims):
    """Over a sliding, spinning impact into the bed, the change of the
    grains' and the body's momentum is exactly the impulse of gravity, the
    user's push and the bed's floor and walls: the contact forces cancel."""
    m, d, soil = _attach("cylinder", 0.01 if dims == 2 else 0.05, dims)
    ag = soil.soil
    _put_on_bed(m, d, ag)
    d.qvel[:] = [0.1, 0.0, -0.2, 0.0, 8.0, 0.0]          # rolling and skidding into it
    b, dt, M = m.body("b").id, m.opt.timestep, m.body("b").mass[0]
    user = np.array([0.02, 0.0, -0.01, 0.0, 0.001, 0.0])
    d.xfrc_applied[b] = user
    ax = [0, 2] if dims == 2 else [0, 1, 2]

    def momentum():
        p = M * d.qvel[:3].copy()
        p[ax] += ag.momentum()
        return p
    p0 = momentum()
    impulse = np.zeros(3)
    touched = 0
    for _ in range(300):
        soil.step(1)
        impulse[ax] -= dt * ag.wall_force
        impulse += dt * (user[:3] + np.array([0, 0, -9.81]) * (M + ag.mass.sum()))
        touched = max(touched, soil.contacts)
    assert touched >= 3
    scale = dt * 300 * 9.81 * (M + ag.mass.sum())
    np.testing.assert_allclose(momentum() - p0, impulse, atol=1e-10 * scale)


def test_attach_grains_bad_input_names_the_parameter():
    import mjsoil
    m, d = _free("sphere", 0.01)
    with pytest.raises(ValueError, match="unknown soil kind 'mud'; valid: carpet, grains"):
        mjsoil.attach(m, d, kind="mud")
    for r in (0.0, -0.001):
        with pytest.raises(ValueError, match=f"grain_radius = {r!r} m is invalid"):
            mjsoil.attach(m, d, kind="grains", grain_radius=r)
    with pytest.raises(ValueError, match=r"grain_radius = 0.002 m holds about .* GiB, more than "
                                         r"the .* GiB allowed.*raise grain_radius to >= "):
        mjsoil.attach(m, d, kind="grains", extent=(-50, 50, -50, 50), depth=1.0)
    with pytest.raises(ValueError, match="unknown grain preset 'dry_sand'; valid: sand"):
        mjsoil.attach(m, d, kind="grains", preset="dry_sand")
    with pytest.raises(ValueError, match="depth = 0.001 m is invalid: the bed must hold one grain"):
        mjsoil.attach(m, d, kind="grains", depth=0.001)
    with pytest.raises(ValueError, match=r"extent = \(0.0, 0.1\) is invalid for dims = 3"):
        mjsoil.attach(m, d, kind="grains", extent=(0.0, 0.1))
    with pytest.raises(ValueError, match="grain_radius = 0.002, depth = None: these set a grain"):
        mjsoil.attach(m, d, kind="carpet", grain_radius=0.002)
    with pytest.raises(ValueError, match="terrain = 'slope:10' is for kind='carpet'"):
        mjsoil.attach(m, d, kind="grains", terrain="slope:10")
    mt, dt_ = _free("sphere", 0.01, dt=1e-3)
    with pytest.raises(ValueError, match=r"model.opt.timestep = 0.001 s exceeds the stability"):
        mjsoil.attach(mt, dt_, kind="grains", extent=(-0.03, 0.03), dims=2, depth=0.01)
    assert mt.geom("floor").contype == 1                 # a refused attach changes nothing
    mg, dg = _free("sphere", 0.01, g=0.0)
    with pytest.raises(ValueError, match="gravity along -z"):
        mjsoil.attach(mg, dg, kind="grains")
    from mjsoil import grains
    assert grains.presets() == grains.presets.names() and "sand" in grains.presets()
