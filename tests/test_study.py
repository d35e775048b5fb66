"""Vehicle designs edited with MjSpec, and studies run on a local Ray."""
import csv
import math

import mujoco
import numpy as np
import pytest

from mjsoil.tools import study as S
from mjsoil.vehicles import design as D
from mjsoil.vehicles import rovers


def _info(xml):
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d, rovers.info(m)


@pytest.mark.parametrize("rover", rovers.names())
def test_design_edits_what_it_says_and_keeps_wheels_on_the_ground(rover):
    m0, d0, i0 = _info(rovers.load_xml(rover))
    low0 = rovers.lowest_point(m0, d0, i0.wheel_geoms_flat)
    des = D.Design(payload=8.0, payload_x=0.25, wheelbase=1.25, clearance=0.04,
                   wheel_radius=i0.wheel_radius * 1.2, wheel_width=i0.wheel_width * 0.8)
    m, d, i = _info(D.apply(rover, des))
    assert i.total_mass == pytest.approx(i0.total_mass + 8.0, rel=1e-9)
    assert i.wheelbase == pytest.approx(1.25 * i0.wheelbase, rel=1e-9)
    assert i.wheel_radius == pytest.approx(1.2 * i0.wheel_radius, rel=1e-9)
    assert i.wheel_width == pytest.approx(0.8 * i0.wheel_width, rel=1e-6)
    # the wheels still touch down where they did; the chassis rides higher by
    # the clearance plus the radius change
    assert rovers.lowest_point(m, d, i.wheel_geoms_flat) == pytest.approx(low0, abs=1e-9)
    lift = float(d.xpos[i.root_body_id][2] - d0.xpos[i0.root_body_id][2])
    assert lift == pytest.approx(0.04 + 0.2 * i0.wheel_radius, abs=1e-9)
    # a payload alone moves the centre of mass by m (x_payload - x_com) / (M + m)
    m, d, i = _info(D.apply(rover, D.Design(payload=8.0, payload_x=0.25)))
    root = i0.root_body_id
    x_com0 = float(d0.subtree_com[root][0] - d0.xpos[root][0])
    shift = float(d.subtree_com[root][0] - d0.subtree_com[root][0])
    assert shift == pytest.approx(8.0 * (0.25 - x_com0) / (i0.total_mass + 8.0), rel=1e-9)


def test_design_defaults_leave_the_rover_as_built_and_bad_factors_are_named():
    m0, d0, i0 = _info(rovers.load_xml("rover4"))
    m, d, i = _info(D.apply("rover4"))
    assert (i.total_mass, i.wheelbase, i.wheel_radius) == (i0.total_mass, i0.wheelbase, i0.wheel_radius)
    np.testing.assert_allclose(d.xpos, d0.xpos, atol=1e-12)
    with pytest.raises(ValueError, match="wheelbase"):
        D.Design(wheelbase=0.0)
    with pytest.raises(ValueError, match="tyre_stiffness.*deformable"):
        D.Design(tyre_stiffness=5000.0)
    with pytest.raises(ValueError, match="payload"):
        D.Design(payload=-1.0)


def test_tyre_stiffness_sets_the_treads_springs():
    soft = D.apply("rover4", D.Design(tires="deformable", tyre_stiffness=4000.0))
    stiff = D.apply("rover4", D.Design(tires="deformable"))
    ms = [mujoco.MjModel.from_xml_string(x) for x in (soft, stiff)]
    names = [mujoco.mj_id2name(ms[0], mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(ms[0].njnt)]
    tread = np.array(["_tread" in n for n in names])
    assert tread.sum() == 4 * 14
    np.testing.assert_allclose(ms[0].jnt_stiffness[tread] / ms[1].jnt_stiffness[tread], 0.5)
    np.testing.assert_array_equal(ms[0].jnt_stiffness[~tread], ms[1].jnt_stiffness[~tread])


def test_study_file_errors_name_the_setting(tmp_path):
    with pytest.raises(ValueError, match="unknown drive 'warp'"):
        S.load(dict(base=dict(drive="warp")))
    with pytest.raises(ValueError, match="step_height = 0.1 is invalid: give a non-empty list"):
        S.load(dict(grid=dict(step_height=0.1)))
    with pytest.raises(ValueError, match="obstacle"):
        S.load(dict(base=dict(obstacle="cliff")))
    with pytest.raises(ValueError, match="plot: x = 'slope' is not a grid factor"):
        S.load(dict(grid=dict(step_height=[0.1]), plot=dict(x="slope")))
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    with pytest.raises(ValueError, match="not valid TOML"):
        S.load(bad)


def test_expand_is_the_grid_product_with_stable_keys():
    st = S.load(dict(base=dict(seconds=1.0), grid=dict(step_height=[0.05, 0.1], payload=[0.0, 5.0, 10.0])))
    runs = S.expand(st)
    assert len(runs) == len(st) == 6
    assert len({r["key"] for r in runs}) == 6
    assert [r["key"] for r in S.expand(st)] == [r["key"] for r in runs]
    assert all(r["seconds"] == 1.0 and r["rover"] == "rover4" for r in runs)


def test_a_tiny_study_runs_on_local_ray_and_resumes(tmp_path):
    """Two runs of rover4 on a soil step, on a local Ray with one worker: the
    low step is climbed at full throttle within the time limit; the table has
    every setting and metric; a second call finds both runs done and runs
    nothing (the rows are read back unchanged)."""
    pytest.importorskip("ray")
    st = S.load(dict(name="tiny", base=dict(rover="rover4", seconds=3.0, goal=1.2, obstacle="step",
                                           step_x=0.3, step_ramp=0.1, cell=0.03),
                     grid=dict(step_height=[0.03, 0.06]), plot=dict(x="step_height")))
    rows = S.run_study(st, tmp_path, workers=1, progress=False)
    assert len(rows) == 2
    with open(tmp_path / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert set(S.METRICS) <= set(table[0]) and set(S.SETTINGS) <= set(table[0])
    for r in table:
        assert r["end"] in ("goal", "stuck", "time", "edge", "diverged")
        assert r["error"] == ""
        assert math.isfinite(float(r["distance_m"])) and float(r["energy_J"]) > 0
    low = next(r for r in table if float(r["step_height"]) == 0.03)
    assert low["success"] == "True" and float(low["distance_m"]) >= 1.2
    assert (tmp_path / "success_map.png").stat().st_size > 0
    again = S.run_study(st, tmp_path, workers=1, progress=False)
    assert sorted(r["key"] for r in again) == sorted(r["key"] for r in rows)
    with open(tmp_path / "results.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 2


def test_slip_control_governs_the_wheel_speed_from_the_slip_target():
    """rover4 on flat dry sand under SlipControl(target=0.02, v_min=0.3):
    rolling on sand needs ~7 % slip (the thrust against compaction
    resistance), more than the target, so the controller spins the wheels at
    its floor: rim speed v_min / (1 - target). Over 4 s from rest the rims
    roll that speed's distance, to 5 % (the start-up), and the rover makes
    it less its slip."""
    from mjsoil.vehicles import controllers
    st = S.load(dict(base=dict(rover="rover4", seconds=4.0, goal=10.0, drive="slip_control",
                               target=0.02, v_min=0.3)))
    r = S.run_one(S.expand(st)[0])
    assert r["end"] == "time" and 0.02 < r["slip"] < 0.15
    rim_speed = r["distance_m"] / (1 - r["slip"]) / 4.0
    assert rim_speed == pytest.approx(0.3 / (1 - 0.02), rel=0.05)
    with pytest.raises(ValueError, match="target"):
        controllers.SlipControl(target=1.0)


def test_dune_task_full_throttle_stalls_on_the_slope():
    """task='dune' draws its slope angle in 18-25 deg at each reset (seeded);
    rover4 at full throttle digs in on it within the episode (the slip-sinkage
    trap the task is about): it stops well short of the 4 m goal."""
    import gymnasium as gym
    import mjsoil  # noqa: F401
    env = gym.make("LooseSoilRover-v0", task="dune")
    _, info = env.reset(seed=3)
    a = info["randomization"]["slope_angle"]
    assert 18.0 <= a <= 25.0
    _, info2 = env.reset(seed=3)
    assert info2["randomization"] == info["randomization"]
    u = env.unwrapped
    x0 = float(u.data.xpos[u.info.root_body_id][0])
    for _ in range(300):               # 15 s
        _, _, term, trunc, _ = env.step(np.ones(env.action_space.shape, np.float32))
        if term or trunc:
            break
    progress = float(u.data.xpos[u.info.root_body_id][0]) - x0
    assert progress < 2.5, progress
    env.close()
    with pytest.raises(ValueError, match="slope_angle"):
        gym.make("LooseSoilRover-v0", task="traverse", randomize=dict(slope_angle=(10, 20)))
