"""LooseSoilRover-v0: Gymnasium/SB3 conformance, determinism, copies, pickling,
vector envs, rendering and input errors."""
import importlib
import os
import pickle

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import mjsoil
from mjsoil.envs import LooseSoilRoverEnv, StepTimings
from mjsoil.envs.rover_env import ENV_TIMESTEP
from mjsoil.envs.tasks import REWARD_TERMS

ID = "mjsoil:LooseSoilRover-v0"
#: a short traverse on a small soil bin: fast to build and step
SMALL = dict(goal_distance=1.0)


def _rollout(env, seed, n=12, actions_seed=None):
    rng = np.random.default_rng(seed if actions_seed is None else actions_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


@pytest.fixture(scope="module")
def env():
    e = gym.make(ID, **SMALL)
    yield e
    e.close()


def test_registered_once_and_reimport_is_safe():
    assert "LooseSoilRover-v0" in gym.registry
    importlib.reload(mjsoil)                      # registering twice must not fail
    spec = gym.spec("LooseSoilRover-v0")
    assert spec.entry_point == "mjsoil.envs.rover_env:LooseSoilRoverEnv"
    assert spec.max_episode_steps == 400


def test_make_and_spaces(env):
    u = env.unwrapped
    assert isinstance(u, LooseSoilRoverEnv)
    assert env.spec.max_episode_steps == 400
    # the bundled rover runs at the env's physics step (2.5 ms), 20 of them per action
    assert u.dt == pytest.approx(0.05) and u.frame_skip == 20
    assert u.model.opt.timestep == ENV_TIMESTEP == 0.0025
    assert env.action_space.shape == (u.model.nu,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    # the documented structure tiles the observation
    sl = list(u.observation_structure.values())
    assert sl[0].start == 0 and sl[-1].stop == obs.size
    assert all(a.stop == b.start for a, b in zip(sl, sl[1:]))
    s = u.observation_structure
    assert obs[s["up"]][2] == pytest.approx(1.0, abs=1e-3)            # resting upright
    assert np.all(obs[s["wheel_force"]] > 0.1)                       # the soil carries it
    assert obs[s["wheel_force"]].sum() == pytest.approx(1.0, rel=0.1)
    assert np.all(obs[s["wheel_sinkage"]] > 0.0)


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env
    e = gym.make(ID, **SMALL, width=64, height=48)
    check_env(e.unwrapped)                        # renders rgb_array and depth_array too
    e.close()


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env
    e = LooseSoilRoverEnv(**SMALL)
    check_env(e, warn=True)
    e.close()


def test_same_seed_same_trajectory_bitwise(env):
    a, ra = _rollout(env, 5)
    b, rb = _rollout(env, 5)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    c, _ = _rollout(env, 6)
    assert not np.array_equal(a[0], c[0])         # the seed moves the start


def test_randomized_same_seed_same_trajectory():
    r = dict(k_phi_scale=(0.5, 2.0), friction_angle=(25, 35), terrain_amplitude=(0.0, 0.02),
             mass_scale=(0.8, 1.2), cohesion_scale=(0.5, 1.5))
    e = gym.make(ID, **SMALL, randomize=r)
    a, _ = _rollout(e, 11, n=6)
    m1 = float(e.unwrapped.model.body_subtreemass[e.unwrapped.info.root_body_id])
    s1 = dict(e.unwrapped.sample)
    b, _ = _rollout(e, 12, n=6)
    assert e.unwrapped.sample != s1
    c, _ = _rollout(e, 11, n=6)
    assert np.array_equal(a, c)
    assert e.unwrapped.sample == s1
    assert float(e.unwrapped.model.body_subtreemass[e.unwrapped.info.root_body_id]) == m1
    assert 0.8 * 50 <= m1 <= 1.2 * 50
    assert 25 <= e.unwrapped.soil.carpet.model.params.friction_angle <= 35
    e.close()


def test_reset_does_not_depend_on_previous_episode(env):
    fresh = gym.make(ID, **SMALL)
    a, _ = _rollout(fresh, 21)
    fresh.close()
    # a long, hard episode first: ruts, full torque, spinning
    env.reset(seed=3)
    for _ in range(30):
        *_, term, trunc, _ = env.step(np.ones(env.action_space.shape))
        if term or trunc:
            break
    b, _ = _rollout(env, 21)
    assert np.array_equal(a, b)


def test_observations_and_infos_are_copies(env):
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    obs2, _, _, _, info2 = env.step(np.zeros(env.action_space.shape))
    assert not np.shares_memory(obs, obs2)
    for arr in (u.data.qpos, u.data.qvel, u.data.xpos, u.data.xmat, u.soil.wrench_geom,
                u.soil.carpet.state.u):
        assert not np.shares_memory(obs2, arr)
    for k in ("wheel_slip", "wheel_sinkage", "wheel_force_N"):
        assert not np.shares_memory(info[k], info2[k])
    keep = obs2.copy()
    obs2[:] = 1e9                                 # the user may scribble on it
    obs3, *_ = env.step(np.zeros(env.action_space.shape))
    assert np.all(np.abs(obs3) < 1e8) and np.all(np.isfinite(keep))


def test_info_reward_terms_and_timings(env):
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.ones(env.action_space.shape))
    assert set(info["reward_terms"]) == set(REWARD_TERMS) == set(info["reward_raw"])
    assert r == pytest.approx(sum(info["reward_terms"].values()), rel=1e-12, abs=1e-12)
    w = env.unwrapped.reward_weights
    for k in REWARD_TERMS:
        assert info["reward_terms"][k] == pytest.approx(w[k] * info["reward_raw"][k])
    assert info["reward_raw"]["progress"] > 0 and info["reward_raw"]["energy"] < 0
    t = info["timings"]
    assert isinstance(t, StepTimings)
    assert {"mujoco", "soil", "observation", "total"} <= set(t.keys())
    assert t["total"] >= t["soil"] > 0
    assert info["wheel_slip"].shape == info["wheel_sinkage"].shape == (4,)
    assert np.all(np.abs(info["wheel_slip"]) <= 1.0)
    assert info["sinkage_max"] > 0.005 and info["energy_J"] > 0


def test_success_flip_and_time_limit():
    e = gym.make(ID, goal_distance=0.3)
    e.reset(seed=0)
    for _ in range(40):
        obs, r, term, trunc, info = e.step(np.ones(4))
        if term:
            break
    assert term and info["is_success"] and info["termination"] == "success"
    assert info["reward_terms"]["success"] == pytest.approx(10.0)
    # flip: lay the rover on its side
    u = e.unwrapped
    e.reset(seed=0)
    a = u._free
    u.data.qpos[a + 3:a + 7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    u.data.qpos[a + 2] += 0.3
    mujoco.mj_forward(u.model, u.data)
    obs, r, term, trunc, info = e.step(np.zeros(4))
    assert term and info["termination"] == "flip"
    e.close()
    e = gym.make(ID, **SMALL, max_episode_steps=3)
    e.reset(seed=0)
    flags = [e.step(np.zeros(4))[3] for _ in range(3)]
    assert flags == [False, False, True]
    e.close()


def test_pickle_roundtrip(env):
    u = env.unwrapped
    a, _ = _rollout(u, 4)
    v = pickle.loads(pickle.dumps(u))
    b, _ = _rollout(v, 4)
    assert np.array_equal(a, b)
    assert v._kwargs == u._kwargs
    v.close()


def test_gymnasium_async_vector_env():
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="async", **SMALL)
    try:
        obs, info = venv.reset(seed=[1, 2])
        assert obs.shape == (2,) + venv.single_observation_space.shape
        for _ in range(3):
            obs, r, term, trunc, info = venv.step(np.ones((2, 4), np.float32))
        assert np.all(np.isfinite(obs)) and r.shape == (2,)
        assert not np.array_equal(obs[0], obs[1])
    finally:
        venv.close()


def test_sb3_subproc_vec_env():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def fn():
        import gymnasium
        import mjsoil  # noqa: F401
        return gymnasium.make(ID, **SMALL)

    venv = SubprocVecEnv([fn, fn], start_method="forkserver")
    try:
        venv.seed(0)
        obs = venv.reset()
        obs, r, done, infos = venv.step(np.ones((2, 4), np.float32))
        assert obs.shape[0] == 2 and np.all(np.isfinite(obs))
        assert "reward_terms" in infos[0]
    finally:
        venv.close()


def test_render_shows_ruts_and_depth():
    e = gym.make(ID, **SMALL, render_mode="rgb_array", width=96, height=72)
    u = e.unwrapped
    e.reset(seed=0)
    f0 = e.render()
    assert f0.shape == (72, 96, 3) and f0.dtype == np.uint8
    hid = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_HFIELD, "soil")
    h0 = u.model.hfield_data.copy()
    for _ in range(15):
        e.step(np.ones(4))
    f1 = e.render()
    h1 = u.model.hfield_data.copy()
    assert hid >= 0 and h1.min() < h0.min() - 1e-3   # the ruts reached the height field
    assert not np.array_equal(f0, f1)
    e.close()
    d = gym.make(ID, **SMALL, render_mode="depth_array", width=64, height=48, camera=None)
    d.reset(seed=0)
    img = d.render()
    assert img.shape == (48, 64) and np.issubdtype(img.dtype, np.floating) and np.all(img > 0)
    d.close()


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo
    e = RecordVideo(gym.make(ID, goal_distance=0.3, render_mode="rgb_array", width=64, height=48),
                    str(tmp_path), episode_trigger=lambda k: True, disable_logger=True)
    e.reset(seed=0)
    for _ in range(40):
        *_, term, trunc, _ = e.step(np.ones(4))
        if term or trunc:
            break
    e.close()
    assert list(tmp_path.glob("*.mp4"))


def test_height_scan_refinement_and_planar_rover():
    e = LooseSoilRoverEnv(**SMALL, height_scan=True, height_scan_size=5)
    obs, _ = e.reset(seed=0)
    scan = obs[e.observation_structure["height_scan"]]
    assert scan.shape == (25,)
    assert np.all(scan < -0.1) and np.ptp(scan) < 0.05       # flat soil, root above it
    e.close()
    r = LooseSoilRoverEnv(**SMALL, refinement=True, height_scan=True, height_scan_size=3)
    obs, _ = r.reset(seed=0)
    assert r.soil.refinement is not None
    obs, *_ = r.step(np.ones(4))
    assert np.all(np.isfinite(obs))
    r.close()
    p = LooseSoilRoverEnv(rover="climber2d", **SMALL, height_scan=True, height_scan_size=4)
    assert p.dims == 2
    obs, _ = p.reset(seed=0)
    assert obs[p.observation_structure["height_scan"]].shape == (4,)
    obs, *_ = p.step(np.ones(p.action_space.shape))
    assert np.all(np.isfinite(obs))
    p.close()


def test_scripted_controller_matches_constant_action():
    from mjsoil.vehicles.controllers import ConstantDrive
    e = LooseSoilRoverEnv(**SMALL)
    a, _ = _rollout(e, 2, n=4, actions_seed=None)
    e.reset(seed=2)
    obs_a = [e.step(np.ones(4))[0] for _ in range(4)]
    e.set_scripted_controller(ConstantDrive(1.0))
    e.reset(seed=2)
    obs_b = [e.step(np.zeros(4))[0] for _ in range(4)]
    assert np.array_equal(np.array(obs_a), np.array(obs_b))
    e.close()


# ------------------------------------------------------------------ bad input
NO_ACTUATORS = """<mujoco><option timestep="0.002"/><worldbody>
  <body name="base" pos="0 0 0.2"><freejoint/><geom type="box" size="0.3 0.2 0.05" mass="10"/>
    <body name="wheel_l" pos="0 0.25 -0.05"><joint name="spin_l" type="hinge" axis="0 1 0"/>
      <geom name="wheel_l_geom" type="cylinder" zaxis="0 1 0" size="0.1 0.03" mass="1"/></body>
  </body></worldbody></mujoco>"""


@pytest.mark.parametrize("kw, match", [
    (dict(rover="tank9"), "rover4"),
    (dict(soil="quicksand"), "dry_sand"),
    (dict(terrain="moon_crater"), "slope"),
    (dict(task="fly"), "traverse"),
    (dict(render_mode="human"), "rgb_array"),
    (dict(control_rate=33.0), "whole number"),
    (dict(frame_skip=0), "frame_skip"),
    (dict(timestep=0.0), "timestep"),
    (dict(timestep=0.003), "whole number"),
    (dict(cell=0.5), "cell"),
    (dict(randomize={"k_phi_scale": (2.0, 0.5)}), "empty range"),
    (dict(randomize={"k_phi_scale": ()}), "two numbers"),
    (dict(randomize={"k_phi_scale": (-1.0, 2.0)}), "unphysical"),
    (dict(randomize={"friction_angle": (30.0, 95.0)}), "unphysical"),
    (dict(randomize={"mass_scale": (0.0, 1.0)}), "unphysical"),
    (dict(randomize={"terrain_amplitude": (-0.01, 0.01)}), "unphysical"),
    (dict(randomize={"gravity": (1, 2)}), "k_phi_scale"),
    (dict(randomize={"mass_scale": (1.0, float("nan"))}), "finite"),
    (dict(reward_weights={"speed": 1.0}), "progress"),
    (dict(rover=NO_ACTUATORS), "no actuators"),
])
def test_bad_arguments_raise_value_error(kw, match):
    with pytest.raises(ValueError, match=match):
        LooseSoilRoverEnv(**{**SMALL, **kw})


def test_timestep_option():
    """timestep= sets the physics step (and the soil's); a user's MJCF keeps
    its own by default, with nothing changed silently."""
    e = LooseSoilRoverEnv(**SMALL, timestep=0.002)
    assert e.model.opt.timestep == 0.002 and e.frame_skip == 25
    assert e.soil.model.opt.timestep == 0.002
    user = NO_ACTUATORS.replace('mass="10"/>', 'mass="10"/>').replace(
        "</mujoco>", '<actuator><motor joint="spin_l" gear="5"/></actuator></mujoco>').replace(
        'timestep="0.002"', 'timestep="0.001"')
    u = LooseSoilRoverEnv(**SMALL, rover=user)
    assert u.model.opt.timestep == 0.001 and u.frame_skip == 50


def test_bad_actions_raise_value_error(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([0.0, np.inf, 0.0, 0.0]))
    obs, *_ = env.step(np.full(4, 7.0))           # finite but out of range: clipped
    assert np.all(np.isfinite(obs))


def test_near_rigid_soil_needs_the_smaller_step_it_is_told():
    """On the near-rigid preset the explicit soil forces are unstable at the
    env's 2.5 ms step: reset says so and names the fix, and with it the
    rover drives as on hard ground."""
    with pytest.raises(RuntimeError, match="timestep=0.001"):
        LooseSoilRoverEnv(**SMALL, soil="rigid").reset(seed=0)
    e = LooseSoilRoverEnv(**SMALL, soil="rigid", timestep=0.001)
    e.reset(seed=0)
    x0 = e.data.qpos[0]
    for _ in range(20):
        obs, r, term, trunc, info = e.step(np.ones(e.action_space.shape))
    assert e.data.qpos[0] - x0 > 0.3 and info["sinkage_max"] < 0.003


def test_climb_soft_edge_is_deep_loose_sand_on_firm_ground():
    """task climb_soft: the carpet's loose layer (rest surface - substratum)
    is SOFT_FIRM_DEPTH thick away from the step's edge and SOFT_EDGE_DEPTH in
    the band around it; driven at full throttle (WheelsOnly) the front wheels
    reach the edge and sink past the firm layer's thickness there, while no
    wheel on the firm ground sinks below its bed."""
    from mjsoil.envs import tasks as T
    from mjsoil.vehicles import controllers as ctl
    from mjsoil.vehicles.rovers import info as rover_info
    env = gym.make(ID, task="climb_soft")
    u = env.unwrapped
    assert u.task.name == "climb_soft" and u.task.rover == "marsokhod"
    cm = u.physics.soil.carpet.model
    j = cm.ny // 2
    depth = cm.rest_z[0, j] - cm.substratum[j]
    lo, hi = u.physics.base_terrain.params["band"]
    firm = (cm.x < lo - T.SOFT_BLEND) | (cm.x > hi + T.SOFT_BLEND)
    core = (cm.x > lo + T.SOFT_BLEND) & (cm.x < hi - T.SOFT_BLEND)
    np.testing.assert_allclose(depth[firm], T.SOFT_FIRM_DEPTH, atol=1e-9)
    np.testing.assert_allclose(depth[core], T.SOFT_EDGE_DEPTH, atol=1e-9)
    inf = rover_info(u.model)
    u.set_scripted_controller(ctl.WheelsOnly(throttle=1.0))
    _, info = env.reset(seed=3)
    zero = np.zeros(env.action_space.shape, np.float32)
    deepest_front, firm_sink = 0.0, []
    for _ in range(80):
        _, _, term, trunc, info = env.step(zero)
        xs = np.array([u.data.xpos[b][0] for b in inf.wheel_body_ids])
        front = int(np.argmax(xs))
        deepest_front = max(deepest_front, float(info["wheel_sinkage"][front]))
        on_firm = xs + inf.wheel_radius < lo - T.SOFT_BLEND
        firm_sink += list(info["wheel_sinkage"][on_firm])
        assert not (term or trunc)
    assert deepest_front > 1.25 * T.SOFT_FIRM_DEPTH
    assert firm_sink and max(firm_sink) <= T.SOFT_FIRM_DEPTH + 1e-6
    env.close()
