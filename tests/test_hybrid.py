"""The hybrid soil: an agglomerate patch resting on a carpet
(``mjsoil.attach(..., grains=box)``, :mod:`mjsoil.cosim.hybrid`)."""
import math

import mujoco
import numpy as np
import pytest

from mjsoil import attach
from mjsoil.cosim import hybrid as H

XML = """<mujoco><option timestep="0.002" integrator="implicitfast"/>
<worldbody><geom type="plane" size="2 2 0.1"/>
<body name="b" pos="{x} 0 {z}"><freejoint/>
<geom name="bg" type="box" size="0.06 0.06 0.03" mass="{m}"/></body>
</worldbody></mujoco>"""
EXTENT = (-0.4, 0.4, -0.3, 0.3)
BOX = (-0.1, 0.1, -0.1, 0.1)
G = 9.81


def _scene(x=0.1, z=0.10, m=2.0, box=BOX, **kw):
    model = mujoco.MjModel.from_xml_string(XML.format(x=x, z=z, m=m))
    data = mujoco.MjData(model)
    soil = attach(model, data, preset="dry_sand", extent=EXTENT, grains=box, depth=0.04, **kw)
    return model, data, soil


@pytest.fixture(scope="module")
def across():
    """A 2 kg box resting across the patch's edge (half over grains, half
    over carpet), after 1 s."""
    model, data, soil = _scene(x=0.1)
    soil.step(500)
    return model, data, soil


def _floor_reference(pos, vel, rad, x0, y0, dx, dy, zs, vs, k, c, mu, gt, kt, hist, h):
    """floor_contacts in plain NumPy, grain by grain, from its formulas."""
    ny, nx = zs.shape
    f = np.zeros_like(pos)
    fc = np.zeros_like(zs)
    anchor = np.zeros(3)
    for g in range(len(pos)):
        u, w = (pos[g, 0] - x0) / dx, (pos[g, 1] - y0) / dy
        if not (0 <= u <= nx - 1 and 0 <= w <= ny - 1):
            continue
        i, j = min(int(u), nx - 2), min(int(w), ny - 2)
        a, b = u - i, w - j
        wts = np.array([[(1 - a) * (1 - b), a * (1 - b)], [(1 - a) * b, a * b]])
        h = (wts * zs[j:j + 2, i:i + 2]).sum()
        # the tangent plane of the bilinear patch at the grain
        grad = np.array([((1 - b) * (zs[j, i + 1] - zs[j, i]) + b * (zs[j + 1, i + 1] - zs[j + 1, i])) / dx,
                         ((1 - a) * (zs[j + 1, i] - zs[j, i]) + a * (zs[j + 1, i + 1] - zs[j, i + 1])) / dy])
        m = np.array([-grad[0], -grad[1], 1.0])
        n = m / np.linalg.norm(m)
        if pos[g, 2] - h >= rad[g]:
            hist[g] = 0.0
            continue
        sv = np.array([(wts * vs[q, j:j + 2, i:i + 2]).sum() for q in range(3)])
        rel = vel[g] - sv
        # spring: minus the gradient of k (r - gap)^2 / 2 (gap = z - h(x, y))
        fn = k * (rad[g] - (pos[g, 2] - h)) * np.linalg.norm(m) - c * rel @ n
        if fn <= 0:
            hist[g] = 0.0
            continue
        t = rel - (rel @ n) * n
        # Cundall-Strack: stretch grown by t h in the tangent plane; the
        # spring capped at mu fn (slip: the stretch follows the cap), else
        # spring + damping, capped at mu fn
        xi = hist[g] - (hist[g] @ n) * n + t * h
        if kt * np.linalg.norm(xi) > mu * fn:
            xi *= mu * fn / (kt * np.linalg.norm(xi))
            ft = kt * xi
        else:
            ft = kt * xi + gt * t
            if np.linalg.norm(ft) > mu * fn:
                ft *= mu * fn / np.linalg.norm(ft)
        hist[g] = xi
        fg = fn * n - ft
        f[g] += fg
        anchor[:2] -= fg[:2]
        fc[j:j + 2, i:i + 2] -= wts * fg[2]
    return f, fc, anchor


def test_floor_contacts_match_a_numpy_reference():
    rng = np.random.default_rng(3)
    ny, nx, dx, dy = 6, 7, 0.02, 0.025
    zs = rng.uniform(-0.01, 0.01, (ny, nx))
    vs = rng.normal(0, 0.05, (3, ny, nx))
    n = 60
    pos = np.column_stack([rng.uniform(-0.01, 0.13, n), rng.uniform(-0.01, 0.13, n),
                           rng.uniform(-0.005, 0.02, n)])
    vel = rng.normal(0, 0.1, (n, 3))
    rad = np.full(n, 0.01)
    hist = rng.normal(0, 1e-4, (n, 3))
    hist_ref = hist.copy()
    args = (pos, vel, rad, 0.0, 0.0, dx, dy, zs, vs, 3000.0, 2.0, 0.6, 4.0, 850.0)
    f = np.zeros((n, 3)); fc = np.zeros((ny, nx)); anchor = np.zeros(3)
    cnt = H.floor_contacts(*args, hist, 2e-4, f, fc, anchor)
    f_ref, fc_ref, a_ref = _floor_reference(*args, hist_ref, 2e-4)
    np.testing.assert_allclose(hist, hist_ref, rtol=0, atol=1e-15)
    assert cnt > 10
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fc, fc_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(anchor, a_ref, rtol=0, atol=1e-12)
    # action = reaction: the carpet's (vertical) and the anchors' (horizontal) share
    np.testing.assert_allclose(f.sum(axis=0), -(anchor + [0, 0, fc.sum()]), atol=1e-12)


def test_action_reaction_exact_across_grains_carpet_bodies(across):
    model, data, soil = across
    soil.step(1)
    # every contact force on the grains has its exact opposite on the
    # bodies, the carpet masses (vertical) or the carpet's anchors
    # (horizontal), in the same physics step
    on_grains = soil.grain_force
    opposite = (soil.grain_wrench[:, :3].sum(axis=0) + soil.anchor_force
                + np.array([0.0, 0.0, soil.carpet_load.sum()]))
    scale = np.abs(on_grains).max()
    assert scale > 10.0                              # the patch's weight, the box's load
    np.testing.assert_allclose(on_grains + opposite, 0.0, atol=1e-12 * scale)
    # the load the carpet masses received is the one the grains gave
    np.testing.assert_array_equal(soil.carpet.bias, soil.carpet_load)
    assert soil.carpet_load.max() <= 0.0            # the grains only push the carpet down
    # the grains' torque on the box is its force about xipos at the contacts:
    # no torque from nowhere (the box is at rest, so torques balance)
    b = 1
    assert abs(soil.grain_wrench[b, 3:] + soil.carpet.wrench_body[b, 3:]).max() < 0.05 * G * 2.0 * 0.06


def test_body_across_the_boundary_is_carried(across):
    model, data, soil = across
    w = 2.0 * G
    fz_grains = soil.grain_wrench[1, 2]
    fz_carpet = soil.carpet.wrench_body[1, 2]
    # at rest: the box's weight is carried, shared between grains and carpet
    assert abs(np.linalg.norm(data.qvel[:3])) < 2e-3
    assert fz_grains + fz_carpet == pytest.approx(w, rel=0.01)
    assert fz_grains > 0.2 * w and fz_carpet > 0.2 * w
    # nothing fell through: every grain's centre is above the carpet's surface
    ag = soil.soil
    zs = soil.carpet.carpet.height(ag.pos[:, 0], ag.pos[:, 1])
    assert (ag.pos[:, 2] - zs).min() > 0.5 * ag.rad.min()
    # the carpet under the patch carries the grains and the box: it is marked
    # (pressed down) under the box's grain half more than at the patch's far side
    car = soil.carpet.carpet
    sink = -car.state.u[2, -1]
    cm = car.model
    i_box = np.searchsorted(cm.x, 0.06); i_far = np.searchsorted(cm.x, -0.08)
    j0 = np.searchsorted(cm.y, 0.0)
    assert sink[j0, i_box] > sink[j0, i_far] > 0.0
    # the grains' weight plus the box's grain share reaches the carpet
    weight = ag.mass.sum() * G
    assert -soil.carpet_load.sum() == pytest.approx(weight + fz_grains, rel=0.02)


def test_patch_at_rest_stays_at_rest():
    # the box rests on the carpet far from the patch
    model, data, soil = _scene(x=-0.3, z=0.035, box=(-0.05, 0.15, -0.1, 0.1))
    ag = soil.soil
    p0 = ag.pos.copy()
    weight = ag.mass.sum() * G
    # settled: the carpet carries the patch's weight (to the residual jitter
    # of the settled grains, ~1e-8 J, ~1 mm/s at sub-micrometre amplitude)
    assert -soil.carpet_load.sum() == pytest.approx(weight, rel=1e-4)
    ke0 = ag.kinetic_energy() + soil.carpet.carpet.kinetic_energy()
    e0 = soil.carpet.carpet.mechanical_energy()
    soil.step(250)
    drift = np.abs(ag.pos - p0).max()
    assert drift < 1e-4                            # [m]: no creep of the settled patch
    assert ag.kinetic_energy() < 1e-6               # [J]; 181 grains, 2 kg
    # no energy gain: the carpet's energy grows only by the work done on it,
    # the box's (it landed on the carpet) and the grains' (tiny: at rest)
    gain = soil.carpet.carpet.mechanical_energy() - e0
    assert abs(soil.grain_work) < 1e-6
    assert gain <= -soil.carpet.soil_work + soil.grain_work + 1e-6
    soil.check_energy()
    assert ke0 < 1e-6
    assert -soil.carpet_load.sum() == pytest.approx(weight, rel=1e-4)
    # its own grains hold the patch's edge: no grain moved off its lattice site
    assert soil.grains.contacts == 0


@pytest.mark.parametrize("box, what", [
    ((0.2, 0.6, -0.1, 0.1), "inside the soil"),          # past the soil's x edge
    ((-0.1, 0.1, -0.5, 0.1), "inside the soil"),
    ((0.1, 0.1, -0.1, 0.1), "empty or inverted along x"),
    ((0.1, -0.1, -0.1, 0.1), "empty or inverted along x"),
    ((-0.1, 0.1, 0.1, -0.1), "empty or inverted along y"),
    ((-0.1, 0.1, -0.1), "give a box"),
    ((-0.1, math.nan, -0.1, 0.1), "finite"),
    ((-0.1, -0.09, -0.1, 0.1), "less than two soil cells"),
])
def test_bad_regions_are_refused(box, what):
    model = mujoco.MjModel.from_xml_string(XML.format(x=0.1, z=0.1, m=2.0))
    data = mujoco.MjData(model)
    with pytest.raises(ValueError, match=what):
        attach(model, data, preset="dry_sand", extent=EXTENT, grains=box, depth=0.04)


def test_bad_patch_options_are_refused():
    model = mujoco.MjModel.from_xml_string(XML.format(x=0.1, z=0.1, m=2.0))
    data = mujoco.MjData(model)
    with pytest.raises(ValueError, match="depth"):
        attach(model, data, extent=EXTENT, grains=BOX, depth=0.005)      # under one grain
    with pytest.raises(ValueError, match="grain_preset"):
        attach(model, data, extent=EXTENT, grains=BOX, grain_preset="mud")
    with pytest.raises(ValueError, match="dims"):
        attach(model, data, extent=EXTENT, grains=BOX, dims=2)
    with pytest.raises(ValueError, match="grain_preset"):
        attach(model, data, extent=EXTENT, grain_preset="sand")           # no patch


# --- the all-grain bank's depth (mjsoil.tools.bank) ----------------------------------

def _newmark_corner(a, b, z):
    """sigma_z / q under a corner of a uniformly loaded a x b rectangle at
    depth z (Newmark 1935, the closed form of Boussinesq's integral)."""
    m, n = a / z, b / z
    s = m * m + n * n + 1.0
    t = 2.0 * m * n * math.sqrt(s)
    return (t / (s + m * m * n * n) * (s + 1.0) / s
            + math.atan2(t, s - m * m * n * n)) / (4.0 * math.pi)


@pytest.mark.parametrize("z", [0.02, 0.1, 0.3])
def test_footing_stress_matches_newmarks_closed_form(z):
    from mjsoil.tools.bank import footing_stress
    L, B, q = 0.11, 0.2, 5000.0
    # the centre of the rectangle is a corner of four quarters; a corner is one
    centre = footing_stress(z, [[0.0, 0.0]], q, L, B, [[0.0, 0.0]], n=60)[0]
    corner = footing_stress(z, [[0.0, 0.0]], q, L, B, [[L / 2, B / 2]], n=60)[0]
    # midpoint rule on 60 x 60 cells: relative error ~ (cell / z)^2 / 24 < 2e-3
    assert centre / q == pytest.approx(4.0 * _newmark_corner(L / 2, B / 2, z), rel=2e-3)
    assert corner / q == pytest.approx(_newmark_corner(L, B, z), rel=2e-3)


def test_feel_depth_is_where_the_rovers_stress_meets_the_ratio_of_the_overburden():
    import mujoco
    from mjsoil.tools import bank
    from mjsoil.vehicles import rovers
    info = rovers.info(mujoco.MjModel.from_xml_string(rovers.load_xml("marsokhod")))
    z = bank.feel_depth(info, step=0.005)
    L = math.sqrt(2 * info.wheel_radius * bank.FEEL_SINKAGE)
    w = np.array(info.wheel_pos)[:, :2]
    q = info.total_mass * G / 6 / (info.wheel_width * L)

    def excess(d):      # the wheels' stress under the most loaded wheel over the criterion
        return bank.footing_stress(d, w, q, L, info.wheel_width, w).max() \
            - bank.FEEL_RATIO * 1590.0 * G * d

    assert excess(z) <= 0.0 < excess(z - 0.005)
