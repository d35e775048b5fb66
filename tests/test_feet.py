"""Small feet on the soil (issue #11): sphere and capsule indenters and a
quadruped, loaded quasi-statically, against Bekker's pressure-sinkage law
over the foot's cap (mjsoil.validation.feet), the bearing capacity and the
rigid substratum. The soil is watched too: its masses stay under the foot
(no sideways escape), do not slip, and come to rest."""
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from mjsoil.cosim.coupler import attach
from mjsoil.soil import presets, terrain
from mjsoil.validation import feet as F

TOL = F.SINKAGE_TOL


# ------------------------------------------------------------ the references
def test_cap_integral_is_the_cap_volume_for_a_linear_soil():
    """With n = 1 and k_c = 0 Bekker's load is k_phi times the volume under
    the original surface: a spherical cap pi z^2 (R - z/3), and for a lying
    capsule the cylinder's circular segment times its length plus the cap."""
    p = dataclasses.replace(presets.get("lunar"), k_c=0.0, n=1.0)
    for R, W in ((0.025, 40.0), (0.015, 5.0), (0.05, 100.0), (0.025, 5.0)):
        z = F.bekker_sphere_sinkage(W, R, p)
        # the columns are pressed to the sphere's lower half: past z = R the
        # volume is the hole's (a cylinder over a hemisphere)
        vol = (math.pi * z * z * (R - z / 3.0) if z <= R
               else math.pi * R * R * (z - R) + 2.0 / 3.0 * math.pi * R ** 3)
        assert p.k_phi * vol == pytest.approx(W, rel=1e-4), (R, W, z)
    R, half, W = 0.02, 0.03, 40.0
    z = F.bekker_capsule_sinkage(W, R, half, p, nodes=801)
    seg = R * R * math.acos((R - z) / R) - (R - z) * math.sqrt(2 * R * z - z * z)
    vol = 2 * half * seg + math.pi * z * z * (R - z / 3.0)
    assert p.k_phi * vol == pytest.approx(W, rel=2e-3)


def test_bearing_capacity_is_terzaghis_circular_footing():
    p = presets.get("dry_sand")
    n_c, _, n_g = F.tm.terzaghi_factors(p.friction_angle)
    R = 0.025
    q = 1.3 * p.cohesion * n_c + 0.3 * p.bulk_density * 9.81 * 2 * R * n_g
    assert F.bearing_capacity(R, p) == pytest.approx(math.pi * R * R * q, rel=1e-12)


# ------------------------------------------------------------ sphere feet
# every Bekker preset: a 2.5 cm sphere foot at 40 N (below each one's bearing
# capacity, 46-317 N); snow, soft, at 40 N on a 5 cm foot (Bekker: 97 mm);
# rigid at 5 mm cells (its 1.6 mm sinkage touches a 9 mm patch)
CASES = [(p, 0.025, 40.0, 0.01) for p in presets.BEKKER if p not in ("snow", "rigid")]
CASES += [("snow", 0.05, 40.0, 0.01), ("rigid", 0.025, 40.0, 0.005)]


@pytest.mark.parametrize("preset, R, W, cell", CASES, ids=[c[0] for c in CASES])
def test_sphere_foot_sinks_as_bekker_and_stays_up(preset, R, W, cell):
    assert W < F.bearing_capacity(R, preset)
    ref = F.bekker_sphere_sinkage(W, R, preset)
    r = F.press_foot(preset, "sphere", R, W, cell=cell, extent=0.1)
    assert r["sinkage"] == pytest.approx(ref, rel=TOL), (r["sinkage"], ref)
    assert r["load"] == pytest.approx(W, rel=0.05)          # the soil carries it
    assert r["lowest"] > 0.1                                  # far above the rock
    # the soil: the masses stay under the foot (before: 7-16 mm sideways at
    # 1 cm cells), nothing slips, and it comes to rest
    assert r["shift"] < 0.25 * cell
    assert r["slip"] < 1e-4
    assert r["vmax"] < 0.1


@pytest.mark.parametrize("R, W, cell", [(0.015, 20.0, 0.0025), (0.05, 100.0, 0.01),
                                        (0.025, 20.0, 0.01)])
def test_sphere_feet_of_every_size_on_dry_sand(R, W, cell):
    """1.5-5 cm, 20-100 N on dry sand (the 1.5 cm foot, buried at 2 R, needs
    fine cells: +36 % at 1 cm, +28 % at 5 mm, +18 % at 2.5 mm)."""
    assert W < F.bearing_capacity(R, "dry_sand")
    ref = F.bekker_sphere_sinkage(W, R, "dry_sand")
    r = F.press_foot("dry_sand", "sphere", R, W, cell=cell, extent=0.06 if cell < 0.005 else 0.12)
    assert r["sinkage"] == pytest.approx(ref, rel=TOL), (r["sinkage"], ref)
    assert r["lowest"] > 0.1 and r["slip"] < 1e-4


@pytest.mark.parametrize("kind, cell", [("capsule_lying", 0.01), ("capsule_standing", 0.005)])
def test_capsule_feet_on_dry_sand(kind, cell):
    """A 2 cm capsule (cylinder half-length 3 cm) at 40 N: lying against its
    own cap integral (cylinder segment and spherical ends), standing against
    the sphere's (its cylinder touches the soil only with vertical sides)."""
    R, half, W = 0.02, 0.03, 40.0
    ref = (F.bekker_capsule_sinkage(W, R, half, "dry_sand") if kind == "capsule_lying"
           else F.bekker_sphere_sinkage(W, R, "dry_sand"))
    r = F.press_foot("dry_sand", kind, R, W, cell=cell, half=half, extent=0.08)
    assert r["sinkage"] == pytest.approx(ref, rel=TOL), (r["sinkage"], ref)
    assert r["lowest"] > 0.1 and r["slip"] < 1e-4


# ------------------------------------------------------------ the substratum
BALL = """<mujoco><option timestep="0.002"/><worldbody>
<body name="ball" pos="0.003 0.004 {z}"><freejoint/>
<geom name="ball" type="sphere" size="{R}" mass="{M}"/></body></worldbody></mujoco>"""


@pytest.mark.parametrize("cell", [0.01, 0.02])
def test_heavy_foot_is_held_by_the_substratum(cell):
    """A 30 kg ball of 2.5 cm radius (294 N, 3x dry sand's bearing capacity)
    on 3 cm of dry sand, let go quasi-statically on a free joint: it punches
    through to the rock, and the rock holds it. Before: it fell through the
    substratum (13 m in 2.5 s). It enters the rock only by the contact's
    penalty, as a sphere on a bed of points of stiffness k_n per area:
    delta = sqrt(W / (pi R k_n)), plus the dip between nodes, R - sqrt(R^2 -
    cell^2 / 2)."""
    R, M, depth = 0.025, 30.0, 0.03
    m = mujoco.MjModel.from_xml_string(BALL.format(z=R + 0.0005, R=R, M=M))
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", cell=cell, terrain=terrain.flat(depth=depth),
                  extent=(-0.12, 0.12, -0.12, 0.12))
    sub = float(soil.carpet.model.substratum.min())
    b = m.body("ball").id
    W = M * 9.81
    low = math.inf
    for k in range(1250):
        d.xfrc_applied[b, 2] = W * max(0.0, 1.0 - d.time / 1.5)
        soil.step()
        low = min(low, d.xpos[b, 2] - R - sub)
    allowed = 1.2 * math.sqrt(W / (math.pi * R * soil.kn)) + R - math.sqrt(R * R - cell * cell / 2)
    assert low > -allowed, f"{low * 1e3:.1f} mm below the substratum (allowed {allowed * 1e3:.1f})"
    assert d.xpos[b, 2] - R - sub < 0.005                 # it did reach the rock
    assert np.hypot(*d.xpos[b, :2]) < 0.05                  # and stays there
    assert float(soil.carpet.sinkage().max()) <= depth + 1e-12


# ------------------------------------------------------------ the quadruped
@pytest.mark.parametrize("preset", ["dry_sand", "lete_sand"])
def test_quadruped_stands_on_sand(preset):
    """A 16.4 kg quadruped (2.5 cm sphere feet) under its PD servos, its
    weight taken over in 1.5 s, then 1.5 s: each foot sinks as Bekker says
    at its own load (a few cm on dry sand, a few mm on LETE sand), none
    goes near the substratum (before: through all 0.30 m of soil and
    1.4-1.8 cm below it in < 0.5 s), the torso holds still, the soil rests."""
    q = F.stand_quadruped(preset, cell=0.01)
    assert q["load"].sum() == pytest.approx(q["mass"] * 9.81, rel=0.02)
    # against Bekker at the largest load each foot carried (dry sand, 1 cm
    # cells: front +9 %, hind +23 %, whose feet slide a few mm as the legs
    # take the load; LETE sand +15 %)
    for sink, load in zip(q["sinkage"], q["peak"]):
        assert sink == pytest.approx(F.bekker_sphere_sinkage(load, 0.025, preset), rel=TOL)
    assert q["sinkage"].max() < 0.06
    assert q["above"] > 0.2
    assert abs(q["torso_drop"]) < 0.005
    assert q["vmax"] < 0.1
