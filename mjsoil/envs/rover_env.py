"""``LooseSoilRover-v0``: a MuJoCo rover on the plastic-carpet soil.

Made with ``gymnasium.make("LooseSoilRover-v0")`` (after ``import mjsoil``)
or ``gymnasium.make("mjsoil:LooseSoilRover-v0")``; the class is
:class:`LooseSoilRoverEnv`. Conventions follow Gymnasium's MuJoCo envs
(``ant_v5.py``): typed keyword arguments, ``frame_skip`` physics steps per
action, an ``observation_structure`` dict, named weighted reward terms in
``info``, seeded resets through ``super().reset(seed=seed)``, time limit by
the ``TimeLimit`` wrapper that ``make`` adds (400 steps = 20 s at 20 Hz).

Split of concerns (as dm_control): the *physics*
(:mod:`mjsoil.envs.physics`) is the rover's MjModel and the soil coupled to
it, built once in ``__init__``; the *arena* is the soil bin and its terrain;
the *task* (:mod:`mjsoil.envs.tasks`) gives the goal, the reward weights and
the defaults; the observation (:mod:`mjsoil.envs.observation`, where its
table is), the reward (:mod:`mjsoil.envs.reward`) and the domain
randomisation (:mod:`mjsoil.envs.randomization`) are modules of their own.
``reset`` restores the pristine soil and ``mj_resetData`` (no state
survives an episode); with soil or terrain randomisation the soil (never
the MuJoCo model) is rebuilt, which takes milliseconds.

Observation: a flat float64 vector of the root's pose and velocity, the
body joints, each wheel's spin, slip, sinkage and soil force and,
optionally, a height scan of the deformed soil; ``observation_structure``
gives the slices (see :mod:`mjsoil.envs.observation`).

Action: one value in [-1, 1] per actuator (``model.nu``), in the model's
actuator order, mapped linearly onto each actuator's ``ctrlrange`` (ctrl =
action for unlimited actuators); out-of-range values are clipped (policies
with Gaussian noise produce them), a wrong shape or a non-finite value is a
ValueError. The bundled rovers' ranges are [-1, 1]: the action is the ctrl.

Reward: ``Σ weight[k] * term[k]`` over :data:`~mjsoil.envs.tasks.REWARD_TERMS`
(progress, energy, slip, tilt, success; see :mod:`mjsoil.envs.tasks`).
``info["reward_terms"]`` holds the weighted terms (they sum to the reward),
``info["reward_raw"]`` the raw ones.

Episode end: *terminated* when the rover reaches the goal (success), flips
(its up axis more than ``flip_angle_deg`` from vertical), leaves the soil (a
wheel centre within one wheel radius of the bin's edge) or the simulation
diverges (``info["termination"]`` says which); *truncated* by the time
limit.

Info (each step): ``x_position, y_position, x_velocity, distance_to_goal``,
``is_success``, ``termination``, ``reward_terms``, ``reward_raw``,
``wheel_slip, wheel_sinkage, wheel_force_N`` (per wheel, copies),
``slip_mean, sinkage_max, energy_J`` (this step), ``episode_energy_J``,
``timings`` (:class:`StepTimings`: wall time of this step per phase).
"""
from __future__ import annotations

import math
import os
import pathlib
import time
from typing import Mapping, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

from .. import _validate as v  # noqa: E402
from ..soil import presets as _presets  # noqa: E402
from ..soil import terrain as _terrain  # noqa: E402
from ..soil.params import SoilParams  # noqa: E402
from ..vehicles import rovers as _rovers  # noqa: E402
from . import randomization as _randomization  # noqa: E402
from . import reward as _reward  # noqa: E402
from . import tasks as _tasks  # noqa: E402
from .observation import Observation  # noqa: E402
from .physics import ENV_TIMESTEP, RoverPhysics  # noqa: E402
from .randomization import RANDOMIZE_KEYS  # noqa: E402

__all__ = ["LooseSoilRoverEnv", "StepTimings", "RANDOMIZE_KEYS", "RENDER_MODES", "ENV_TIMESTEP"]

RENDER_MODES = ("rgb_array", "depth_array")
#: a wheel whose soil force exceeds this [N] is in contact: its slip counts
#: in the reward's slip term
CONTACT_FORCE = 1.0


class StepTimings:
    """Wall time of one env step per phase [s]: the coupler's phases
    (``mujoco``, ``soil``, ``refinement``: :class:`mjsoil.cosim.coupler.Timers`),
    ``observation`` (observation, reward, info) and ``total``. Index it like a
    dict (``t["soil"]``) or call :meth:`as_dict`.

    A wall-clock time is not part of the transition: two ``StepTimings``
    compare equal when they name the same phases, whatever their values, so
    that same-seed determinism checks compare what the env computes."""

    __slots__ = ("_d",)

    def __init__(self, **phases):
        self._d = {k: float(v) for k, v in phases.items()}

    def __getitem__(self, key):
        return self._d[key]

    def __getattr__(self, key):
        try:
            return self._d[key]
        except KeyError:
            raise AttributeError(key) from None

    def keys(self):
        return list(self._d)

    def as_dict(self) -> dict:
        return dict(self._d)

    def __eq__(self, other):
        return isinstance(other, StepTimings) and other.keys() == self.keys()

    __hash__ = None

    def __repr__(self):
        return "StepTimings(" + ", ".join(f"{k}={v * 1e3:.3f} ms" for k, v in self._d.items()) + ")"

    def __getstate__(self):
        return self._d

    def __setstate__(self, d):
        self._d = dict(d)


def _integer(name, value, lo, hi, what=""):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not lo <= value <= hi:
        raise ValueError(f"{name} = {value!r} is invalid: an integer in [{lo}, {hi}]{what}")
    return int(value)


def _soil(soil):
    if isinstance(soil, SoilParams):
        return soil
    if not isinstance(soil, str):
        raise ValueError(f"soil must be a preset name or a SoilParams, got {soil!r}; valid "
                         f"names: {', '.join(_presets.names())}")
    return _presets.get(soil)


class LooseSoilRoverEnv(gym.Env):
    """A rover on deformable loose soil (see the module docstring for the
    observation, action, reward and episode structure).

    Parameters
    ----------
    rover : bundled rover name (``rover4``, ``marsokhod``, ``climber2d``), a path
        to a user MJCF file or MJCF text; default: the task's rover. The model
        needs actuators and wheel bodies (``mjsoil/wheels`` or bodies named
        ``*wheel*`` with a hinge), see :mod:`mjsoil.vehicles.rovers`.
    soil : preset name (:func:`mjsoil.soil.presets.names`) or a :class:`SoilParams`;
        default: the task's soil.
    terrain : a :class:`mjsoil.soil.terrain.Terrain`, a name or ``"name:value"``
        (:func:`mjsoil.soil.terrain.get`); default: the task's terrain.
    task : ``"traverse"``, ``"climb"``, ``"climb_soft"`` or ``"dune"`` (:mod:`mjsoil.envs.tasks`).
    control_rate : actions per simulated second [Hz] (default 20);
        ``frame_skip = 1 / (control_rate * timestep)`` must be a whole number.
    frame_skip : physics steps per action; give this *or* control_rate.
    timestep : the physics step [s], set on the model (``model.opt.timestep``).
        Default None: :data:`ENV_TIMESTEP` (2.5 ms) for the bundled rovers,
        whose MJCF says 2 ms, the reference step of the rollouts and
        benchmarks; a user's MJCF keeps its own. At 2.5 ms traverse gives
        the same distance to 0.2 % and the same sinkage to 1 % as at 2 ms,
        for 18 % less time per env step (docs/rl.md).
    cell : soil grid spacing [m], 0.01 .. 0.05 (default 0.025, or the accuracy's).
    accuracy : None, or the relative error (0 < a <= 1) asked of the soil:
        cell, margin and substeps from the measured table
        (``attach(accuracy=)``, :mod:`mjsoil.cosim.accuracy`); without an
        explicit ``timestep``/``frame_skip`` the physics step is refined to
        what the accuracy needs. The choice: ``env.physics.soil.report["accuracy"]``.
    refinement : add the paper's refinement surface (§6) between the carpet
        and the rover, passed through to :func:`mjsoil.cosim.coupler.attach`
        (``refinement=``): it is coupled both ways (its pushes join the
        wheels' wrenches, its reaction acts on the carpet), and the height
        scan and the rendering show it. ``refinement_factor``: masses per
        carpet cell along each axis (default 2); ``refinement_rate``: its
        sampling rate [Hz] (default 100; a whole number of physics steps).
    randomize : dict ``{key: (low, high)}`` of ranges sampled uniformly at each
        reset from the env's seeded generator; keys :data:`RANDOMIZE_KEYS`.
        None (default): the task's own ranges (:attr:`TaskSpec.randomize`;
        only ``dune`` has some); ``{}``: none.
    height_scan : append the local height scan of the deformed soil;
        ``height_scan_size`` points a side (default 9), ``height_scan_spacing``
        [m] (default 0.15).
    goal_distance : [m] ahead of the start (default: the task's).
    reward_weights : overrides of the task's weights, by term name.
    flip_angle_deg : tilt that ends an episode (default 60).
    settle_time : seconds of physics with neutral controls at reset, so that an
        episode starts with the rover resting in the soil (default 0.4).
    reset_noise_scale : start noise: x, y uniform in ±scale [m], yaw in
        ±2.5 scale [rad] (free-floating rovers), default 0.02.
    grousers, tires : rover options (:func:`mjsoil.vehicles.rovers.load_xml`).
    render_mode : None, ``"rgb_array"`` or ``"depth_array"`` (headless only).
    width, height : frame size [px]. camera : a model camera name (default
        ``"track"``) or None for a free camera following the rover.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(self, rover: str | os.PathLike | None = None,
                 soil: str | SoilParams | None = None,
                 terrain: str | _terrain.Terrain | None = None,
                 task: str = "traverse", *,
                 control_rate: float | None = None, frame_skip: int | None = None,
                 timestep: float | None = None, cell: float | None = None,
                 accuracy: float | None = None,
                 refinement: bool = False, refinement_factor: int = 2,
                 refinement_rate: float = 100.0,
                 randomize: Mapping[str, Sequence[float]] | None = None,
                 height_scan: bool = False, height_scan_size: int = 9,
                 height_scan_spacing: float = 0.15,
                 goal_distance: float | None = None,
                 reward_weights: Mapping[str, float] | None = None,
                 flip_angle_deg: float = 60.0, settle_time: float = 0.4,
                 reset_noise_scale: float = 0.02,
                 grousers: bool = False, tires: str = "rigid",
                 render_mode: str | None = None, width: int = 640, height: int = 480,
                 camera: str | None = "track"):
        self._kwargs = dict(rover=rover, soil=soil, terrain=terrain, task=task,
                            control_rate=control_rate, frame_skip=frame_skip,
                            timestep=timestep, cell=cell, accuracy=accuracy,
                            refinement=refinement, refinement_factor=refinement_factor,
                            refinement_rate=refinement_rate,
                            randomize=randomize, height_scan=height_scan,
                            height_scan_size=height_scan_size,
                            height_scan_spacing=height_scan_spacing,
                            goal_distance=goal_distance, reward_weights=reward_weights,
                            flip_angle_deg=flip_angle_deg, settle_time=settle_time,
                            reset_noise_scale=reset_noise_scale, grousers=grousers,
                            tires=tires, render_mode=render_mode, width=width, height=height,
                            camera=camera)
        from ..tools import render as _render
        self._render_mod = _render

        # ---- task, names, options (fail fast, before anything heavy) -------
        self.task = _tasks.get(task)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: "
                             f"{', '.join(RENDER_MODES)} (or None); 'human' is not supported "
                             f"headless")
        self.render_mode = render_mode
        self.width = _integer("width", width, 16, 4096, " pixels")
        self.height = _integer("height", height, 16, 4096, " pixels")
        if camera is not None and not isinstance(camera, str):
            raise ValueError(f"camera must be a camera name or None, got {camera!r}")
        self.camera = camera
        rover = self.task.rover if rover is None else rover
        if isinstance(rover, (str, os.PathLike)) and not (
                isinstance(rover, str) and (rover in _rovers.names() or rover.lstrip().startswith("<"))) \
                and not pathlib.Path(rover).expanduser().is_file():
            raise ValueError(f"unknown rover {str(rover)!r}; valid: {', '.join(_rovers.names())} "
                             f"(or the path to an MJCF file)")
        self.params = _soil(self.task.soil if soil is None else soil)
        self.cell = None if cell is None else v.in_range("cell", cell, 0.01, 0.05, "m")
        self.flip_angle_deg = v.in_range("flip_angle_deg", flip_angle_deg, 1.0, 180.0, "deg")
        self.settle_time = v.in_range("settle_time", settle_time, 0.0, 10.0, "s")
        self.reset_noise_scale = v.in_range("reset_noise_scale", reset_noise_scale, 0.0, 0.5, "m")
        self.randomize = _randomization.check(self.task.randomize if randomize is None
                                              else randomize)
        if "slope_angle" in self.randomize and not (self.task.sloped and terrain is None):
            raise ValueError("randomize['slope_angle'] needs a sloped task's own terrain "
                             "(task='dune', terrain=None)")
        self.height_scan = bool(height_scan)
        self.height_scan_size = _integer("height_scan_size", height_scan_size, 1, 64,
                                         " (points a side)")
        self.height_scan_spacing = v.in_range("height_scan_spacing", height_scan_spacing,
                                              1e-3, 1.0, "m")
        self.goal_distance = self.task.goal_distance if goal_distance is None else \
            v.in_range("goal_distance", goal_distance, 0.1, 100.0, "m")
        self.reward_weights = dict(self.task.reward_weights)
        for k, w in dict(reward_weights or {}).items():
            if k not in _tasks.REWARD_TERMS:
                raise ValueError(f"unknown reward term {k!r}; valid: {', '.join(_tasks.REWARD_TERMS)}")
            self.reward_weights[k] = v.in_range(f"reward_weights[{k!r}]", w, -1e6, 1e6)
        if not isinstance(refinement, (bool, np.bool_)):
            raise ValueError(f"refinement must be True or False, got {refinement!r}")
        self.refinement = bool(refinement)
        refine = dict(shape=_integer("refinement_factor", refinement_factor, 1, 8),
                      rate=v.in_range("refinement_rate", refinement_rate, 1.0, 1e4, "Hz")) \
            if self.refinement else None

        # ---- the physics, the observation of it, the spaces -----------------
        ph = self.physics = RoverPhysics(
            rover, grousers=grousers, tires=tires, timestep=timestep, control_rate=control_rate,
            frame_skip=frame_skip, params=self.params, terrain=terrain, task=self.task,
            goal_distance=self.goal_distance, cell=self.cell, refinement=refine,
            accuracy=accuracy,
            headroom=self._headroom(),
            width=self.width, height=self.height)
        self.model, self.data, self.info = ph.model, ph.data, ph.info
        self.cell = ph.cell
        self.dims, self.frame_skip, self.dt = ph.dims, ph.frame_skip, ph.dt
        self.goal_x, self.extent = ph.goal_x, ph.extent
        self._free = ph.free
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.dt)))
        self._observe = Observation(ph, self.height_scan, self.height_scan_size,
                                    self.height_scan_spacing)
        self.observation_structure = self._observe.structure
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self._observe.size,),
                                            dtype=np.float64)

        # ---- episode state ----------------------------------------------------
        self._renderer = None
        self._render_cam = None
        self._controller = None
        self._last_obs = None
        self._needs_reset = True
        self._episode_energy = 0.0
        self.sample = {}

    def _headroom(self) -> float:
        """Extra height [m] of the visual height field for what randomisation
        can draw: roughness, and a steeper slope than the task's own terrain
        (its rise over the bin's length, a quarter of it each way)."""
        room = self.randomize.get("terrain_amplitude", (0.0, 0.0))[1]
        if "slope_angle" in self.randomize:
            length = self.goal_distance + self.task.behind + self.task.ahead
            hi = math.radians(self.randomize["slope_angle"][1])
            base = self.task.terrain(0.0).params["angle_deg"]     # the probe soil's angle
            lo = math.radians(min(self.randomize["slope_angle"][0], base))
            room = max(room, 0.25 * (math.tan(hi) - math.tan(lo)) * length)
        return room

    @property
    def soil(self):
        """The soil coupling (:class:`mjsoil.cosim.coupler.SoilCoupling`); a
        new one after a reset with soil randomisation."""
        return self.physics.soil

    # --------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        ph = self.physics
        self.sample = _randomization.sample(self.randomize, rng)
        soil = None
        if any(k in self.sample for k in _randomization.SOIL_KEYS):
            base = ph.base_terrain
            if "slope_angle" in self.sample:
                base = self.task.terrain(float(ph.start_xy[0]), angle=self.sample["slope_angle"])
            soil = _randomization.sampled_soil(self.sample, self.params, base, rng, ph.extent)
        ph.reset(rng, soil=soil, mass_scale=self.sample.get("mass_scale"),
                 noise=self.reset_noise_scale, settle_time=self.settle_time)
        self._episode_energy = 0.0
        self._needs_reset = False
        if self._controller is not None:
            self._controller.reset()
        self._t0_sim = float(self.data.time)
        obs = self._observe(ph)
        self._last_obs = obs
        info = self._info_base()
        info.update(episode_energy_J=0.0, randomization=dict(self.sample))
        return obs.copy(), info

    # ---------------------------------------------------------------- step
    def set_scripted_controller(self, controller) -> None:
        """Drive the rover with a scripted controller (``ctrl = controller(t,
        model, data)``, :mod:`mjsoil.vehicles.controllers`) called at every physics
        step instead of the action (which is still checked); None restores
        the action. Used by the baselines so that they are scored exactly as
        a policy is."""
        if controller is not None:
            if not callable(controller):
                raise ValueError(f"controller must be callable (t, model, data) -> ctrl, got {controller!r}")
            if hasattr(controller, "bind"):
                controller.bind(self.model)
            if hasattr(controller, "reset"):
                controller.reset()
        self._controller = controller

    def _check_action(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action has shape {a.shape}, expected {self.action_space.shape} "
                             f"(one value in [-1, 1] per actuator: "
                             f"{', '.join(self.physics.actuator_names())})")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains a non-finite value: {a!r}")
        return np.clip(a, -1.0, 1.0)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (first, and after the simulation "
                               "diverged)")
        t_start = time.perf_counter()
        a = self._check_action(action)
        ph, d = self.physics, self.data
        root = self.info.root_body_id
        tm0 = ph.timer_values()
        x_before = float(d.xpos[root][0])
        energy, diverged = ph.step(ph.ctrl_mid + ph.ctrl_half * a, self.frame_skip,
                                   self._controller)
        t_phys = time.perf_counter()
        self._episode_energy += energy
        up_z = float(d.xmat[root][8])
        if diverged is None:
            obs = self._observe(ph)
            self._last_obs = obs
        else:
            obs = self._last_obs
        x_after = float(d.xpos[root][0]) if diverged is None else x_before
        termination = _reward.episode_end(diverged is not None, x_after, self.goal_x, up_z,
                                          self.flip_angle_deg, ph.off_soil)
        raw = _reward.raw_terms(x_after - x_before, self.dt, energy, ph.slip,
                                ph.force > CONTACT_FORCE, up_z, termination == "success")
        terms, reward = _reward.weigh(raw, self.reward_weights)
        if diverged is not None:
            self._needs_reset = True           # the state is not finite: only reset helps
        info = self._info_base()
        tm1 = ph.timer_values()
        t_end = time.perf_counter()
        info.update(
            x_velocity=raw["progress"], is_success=termination == "success",
            termination=termination, reward_terms=terms, reward_raw=raw,
            energy_J=energy, episode_energy_J=self._episode_energy,
            timings=StepTimings(**{k: tm1[k] - tm0[k] for k in tm1},
                                observation=t_end - t_phys, total=t_end - t_start))
        if diverged is not None:
            info["error"] = diverged
        return obs.copy(), reward, termination is not None, False, info

    def _info_base(self):
        d, ph = self.data, self.physics
        root = self.info.root_body_id
        x, y = float(d.xpos[root][0]), float(d.xpos[root][1])
        return dict(x_position=x, y_position=y, distance_to_goal=self.goal_x - x,
                    wheel_slip=ph.slip.copy(), wheel_sinkage=ph.sink.copy(),
                    wheel_force_N=ph.force.copy(),
                    slip_mean=float(np.abs(ph.slip).mean()),
                    sinkage_max=float(ph.sink.max()), sim_time=float(d.time) - self._t0_sim)

    # ------------------------------------------------------------- rendering
    def render(self):
        """An RGB frame (H, W, 3) uint8 or a depth image (H, W) float32 [m],
        with the soil's current surface (ruts included) uploaded to the
        renderer's height field just before drawing."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with "
                            "render_mode='rgb_array' or 'depth_array'")
            return None
        r = self._renderer
        if r is None:
            try:
                r = mujoco.Renderer(self.model, height=self.height, width=self.width)
            except Exception as e:
                raise RuntimeError(
                    f"cannot open an OpenGL context for rendering ({e}); headless machines "
                    f"need MUJOCO_GL=egl (or osmesa) set before mujoco is first imported "
                    f"(MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r})") from e
            if self.render_mode == "depth_array":
                r.enable_depth_rendering()
            self._renderer = r
            self._render_cam = self._render_mod.Camera(self.camera, self.info.root_body_id).resolve(self.model)
        s = self.soil           # what the soil looks like: the refinement surface when on
        self._render_mod.update_hfield(
            self.model, s.refinement if getattr(s, "refinement", None) is not None else s.carpet, r)
        cam = self._render_cam
        if isinstance(cam, mujoco.MjvCamera):
            cam.lookat[:] = self.data.xpos[self.info.root_body_id]
        r.update_scene(self.data, camera=cam)
        return r.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # ------------------------------------------------------------- pickling
    def __getstate__(self):
        """Pickles the configuration (the kwargs) and the seeded generator; the
        unpickled env is rebuilt from them and must be reset (episode state is
        not carried)."""
        return dict(kwargs=self._kwargs,
                    rng=None if self._np_random is None else self._np_random.bit_generator.state)

    def __setstate__(self, state):
        self.__init__(**state["kwargs"])
        if state.get("rng") is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["rng"]
