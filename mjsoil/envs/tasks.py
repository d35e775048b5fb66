"""Tasks of :class:`~mjsoil.envs.rover_env.LooseSoilRoverEnv` (the dm_control
split: the *arena* is the soil bin and its terrain, the *task* says where to
go, what is rewarded and when an episode ends; the physics is the coupler's).

=========== =========== ========= ====================================== ===========
task        rover       soil      terrain                                goal
=========== =========== ========= ====================================== ===========
traverse    rover4      dry_sand  flat, 0.3 m of loose soil              +4.0 m in x
climb       marsokhod   dry_sand  a soil step 0.12 m high, C1 ramp       +2.0 m in x
                                  0.10 m wide, centred 1.0 m ahead       (rear axle
                                                                         on top)
climb_soft  marsokhod   dry_sand  the climb's step on firm ground (0.04  as climb
                                  m of loose sand on the substratum),
                                  its edge a band of deep loose sand
                                  (0.3 m) from 0.2 m before to 0.3 m
                                  past the ramp's middle (C1 blends)
dune        rover4      dry_sand  flat run-up, then a slope of loose     +4.0 m in x
                                  sand rising along +x from 0.8 m        (~1.2 m up
                                  ahead (C1 fillet 0.3 m); the angle     the slope)
                                  drawn in 18-25 deg at each reset,
                                  the soil's strength randomised too
=========== =========== ========= ====================================== ===========

``climb_soft`` is the climb with a soft edge. The carpet has one soil preset
(one set of strength parameters for every mass), so the edge is made soft by
what the terrain can vary from place to place: the depth of loose soil above
the rigid substratum. Away from the edge that layer is thin (4 cm over a
hard bed: a rolling wheel sinks 13-21 mm into it, as into deep soil, but a
wheel that spins in place digs through it to the bed); at the edge it is deep
(0.3 m, the plain climb's depth everywhere), so the front wheels that reach
the edge sink into a drift of loose sand (66 mm) just where they must climb.

``dune`` is the slip-sinkage trap of planetary rovers: at full throttle on
dry sand rover4's wheels spin, dig in and stall on slopes past ~18 deg (the
study ``studies/rover4_slope.toml`` measures it); control has to keep the slip
low. Its :attr:`TaskSpec.randomize` ranges apply when the env is made without
``randomize`` (give ``randomize={}`` for the fixed 21.5 deg slope on the plain
preset).

Distances are measured from the rover's start (its root body at the
model's ``qpos0``). The soil bin reaches :attr:`TaskSpec.behind` m behind
the start, :attr:`TaskSpec.ahead` m past the goal and
:attr:`TaskSpec.half_width` m either side (a 2D chain for planar rovers).

Reward terms (raw values; the env multiplies each by its weight, see
``reward_weights`` and ``info["reward_terms"]``):

``progress``  forward speed of the root body toward the goal, Δx / Δt [m/s]
``energy``    minus the mean positive mechanical power of all actuators over
              the control step, Σ max(0, force · velocity) [W]
``slip``      minus the mean |longitudinal slip| of the wheels that touch
              the soil (slip in [-1, 1], see the env's observation table)
``tilt``      minus (1 - cos tilt): 0 upright, -1 on the side
``success``   1 on the step the root body reaches the goal x, else 0
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from ..soil import terrain as _terrain

__all__ = ["TaskSpec", "TASKS", "REWARD_TERMS", "names", "get"]

#: the reward terms, in the order they are reported
REWARD_TERMS = ("progress", "energy", "slip", "tilt", "success")


def _flat(x_start: float) -> _terrain.Terrain:
    return _terrain.flat(depth=0.3)


def _climb_step(x_start: float) -> _terrain.Terrain:
    return _terrain.climb_step(x_start)


#: climb_soft: the loose-sand depth [m] of the firm ground, of the soft band
#: at the step's edge, the band's extent [m] behind and past the edge (the
#: middle of the step's ramp) and the width [m] of its C1 transitions
SOFT_FIRM_DEPTH, SOFT_EDGE_DEPTH = 0.04, 0.3
SOFT_BAND_BEHIND, SOFT_BAND_PAST, SOFT_BLEND = 0.2, 0.3, 0.05


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _climb_soft(x_start: float) -> _terrain.Terrain:
    """The climb's step (same surface), on firm ground except at its edge:
    SOFT_FIRM_DEPTH m of loose sand over the rigid substratum everywhere (a
    thin layer on a hard bed: no wheel sinks deeper than that), and
    SOFT_EDGE_DEPTH m of it in a band around the edge, from SOFT_BAND_BEHIND m
    before the ramp's middle to SOFT_BAND_PAST m past it (a drift of loose
    sand banked against a ledge), blended over SOFT_BLEND m (C1)."""
    x0 = x_start + 1.0
    base = _terrain.climb_step(x_start, depth=SOFT_FIRM_DEPTH)
    lo, hi, w = x0 - SOFT_BAND_BEHIND, x0 + SOFT_BAND_PAST, SOFT_BLEND

    def depth(x, y):
        band = _smoothstep((x - lo) / w + 0.5) * _smoothstep((hi - x) / w + 0.5)
        return SOFT_FIRM_DEPTH + (SOFT_EDGE_DEPTH - SOFT_FIRM_DEPTH) * band + 0.0 * y

    return _terrain.Terrain("climb_soft", base.height_fn, depth,
                            dict(base.params, firm_depth=SOFT_FIRM_DEPTH,
                                 edge_depth=SOFT_EDGE_DEPTH, band=(lo, hi), blend=w))


#: the dune: slope angle [deg] without randomisation, the slope's foot ahead of
#: the start [m], the fillet's length [m] (slope from 0 to full over it)
DUNE_ANGLE, DUNE_FOOT, DUNE_FILLET = 21.5, 0.8, 0.3


def _dune(x_start: float, angle: float = DUNE_ANGLE) -> _terrain.Terrain:
    """Flat, then rising at ``angle`` [deg] along +x from ``x_start + DUNE_FOOT``
    (a parabolic fillet of DUNE_FILLET m: the slope grows linearly, C1)."""
    t = math.tan(math.radians(angle))
    x0, w = x_start + DUNE_FOOT, DUNE_FILLET

    def fn(x, y):
        s = np.clip(x - (x0 - 0.5 * w), 0.0, w)
        return t * (s * s / (2 * w) + np.maximum(x - (x0 + 0.5 * w), 0.0))

    return _terrain.Terrain("dune", fn, 0.3, {"angle_deg": float(angle), "foot_x": x0,
                                               "fillet_m": w})


@dataclass(frozen=True)
class TaskSpec:
    """One task: defaults for the arena, the goal and the reward weights."""
    name: str
    description: str
    rover: str                      # default rover
    soil: str                       # default soil preset
    terrain: Callable[[float], _terrain.Terrain] = field(repr=False)  # x_start -> Terrain
    goal_distance: float            # [m] ahead of the start, along +x
    reward_weights: Mapping[str, float]
    behind: float = 1.0             # soil behind the start [m]
    ahead: float = 1.0              # soil past the goal [m]
    half_width: float = 1.5         # soil either side of the start [m]
    #: default domain randomisation {key: (low, high)} (the env's ``randomize``
    #: when it is None); ``slope_angle`` needs a terrain callable taking ``angle``
    randomize: Mapping[str, tuple] = field(default_factory=dict)
    sloped: bool = False            # terrain(x_start, angle=deg) is accepted


TASKS: Mapping[str, TaskSpec] = MappingProxyType({
    "traverse": TaskSpec(
        name="traverse",
        description="cross 4 m of loose soil toward a goal line at x = start + 4 m",
        rover="rover4", soil="dry_sand", terrain=_flat, goal_distance=4.0,
        reward_weights=MappingProxyType(dict(progress=1.0, energy=5e-4, slip=0.1, tilt=1.0,
                                             success=10.0))),
    "climb": TaskSpec(
        name="climb",
        description="get over a 12 cm soil step 1 m ahead; success when the root body is "
                    "1 m past the step (all six wheels on top for marsokhod)",
        rover="marsokhod", soil="dry_sand", terrain=_climb_step, goal_distance=2.0,
        reward_weights=MappingProxyType(dict(progress=1.0, energy=2e-4, slip=0.05, tilt=1.0,
                                             success=10.0))),
    "climb_soft": TaskSpec(
        name="climb_soft",
        description="get over the climb's 12 cm step on firm ground (4 cm of loose sand on a "
                    "hard bed) whose edge is a band of deep loose sand (0.3 m, from 0.2 m "
                    "before to 0.3 m past the edge); success as in climb",
        rover="marsokhod", soil="dry_sand", terrain=_climb_soft, goal_distance=2.0,
        reward_weights=MappingProxyType(dict(progress=1.0, energy=2e-4, slip=0.05, tilt=1.0,
                                             success=10.0))),
    "dune": TaskSpec(
        name="dune",
        description="climb a loose-sand slope of 18-25 deg: success 4 m ahead of the start, "
                    "about 1.2 m up the slope",
        rover="rover4", soil="dry_sand", terrain=_dune, goal_distance=4.0,
        # tilt weighs less than on flat tasks: the slope itself tilts the rover
        # by 18-25 deg (1 - cos = 0.05-0.09 a step); a flip still ends the episode
        reward_weights=MappingProxyType(dict(progress=1.0, energy=5e-4, slip=0.1, tilt=0.2,
                                             success=10.0)),
        ahead=1.2,
        randomize=MappingProxyType(dict(slope_angle=(18.0, 25.0), k_phi_scale=(0.8, 1.25),
                                        cohesion_scale=(0.5, 1.5), friction_angle=(26.0, 30.0))),
        sloped=True),
})


def names() -> list[str]:
    """Names of the tasks."""
    return list(TASKS)


def get(name) -> TaskSpec:
    """The :class:`TaskSpec` called ``name`` (a TaskSpec is returned as is)."""
    if isinstance(name, TaskSpec):
        return name
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid: {', '.join(TASKS)}")
    return TASKS[name]
