"""Domain randomisation of the env: ranges ``{key: (low, high)}`` sampled
uniformly at each reset from the env's seeded generator, over the soil's
strength, the terrain's roughness and the rover's mass."""
from __future__ import annotations

import math
from typing import Mapping

from ..soil import terrain as _terrain

__all__ = ["RANDOMIZE_KEYS", "SOIL_KEYS", "check", "sample", "sampled_soil"]

#: domain-randomisation keys: (meaning, valid open/closed bounds of a range)
RANDOMIZE_KEYS = {
    "k_phi_scale": "factor on the soil's hardening coefficient (k_phi, or p0 for "
                   "exponential hardening), > 0",
    "cohesion_scale": "factor on the soil's cohesion, >= 0",
    "friction_angle": "soil internal friction angle [deg], in (0, 90)",
    "terrain_amplitude": "rms height [m] >= 0 of seeded random roughness (1 m wavelength) "
                         "added to the task's terrain",
    "mass_scale": "factor on every rover body's mass and inertia, > 0",
    "slope_angle": "angle [deg] in (0, 45) of a sloped task's terrain (task 'dune')",
}
#: the keys that need a new soil at reset
SOIL_KEYS = ("k_phi_scale", "cohesion_scale", "friction_angle", "terrain_amplitude",
             "slope_angle")
_LIMITS = {  # (lo, lo_open, hi, hi_open)
    "k_phi_scale": (0.0, True, math.inf, True),
    "cohesion_scale": (0.0, False, math.inf, True),
    "friction_angle": (0.0, True, 90.0, True),
    "terrain_amplitude": (0.0, False, 0.5, False),
    "mass_scale": (0.0, True, math.inf, True),
    "slope_angle": (0.0, True, 45.0, True),
}


def check(randomize) -> dict:
    """The ranges ``{key: (low, high)}`` as floats (None: none), each inside
    its key's physical bounds."""
    if randomize is None:
        return {}
    if not isinstance(randomize, Mapping):
        raise ValueError(f"randomize must be a dict of ranges {{key: (low, high)}}, got "
                         f"{randomize!r}; valid keys: {', '.join(RANDOMIZE_KEYS)}")
    out = {}
    for key, rng in randomize.items():
        if key not in RANDOMIZE_KEYS:
            raise ValueError(f"unknown randomize key {key!r}; valid: {', '.join(RANDOMIZE_KEYS)}")
        try:
            vals = tuple(float(a) for a in rng)
        except (TypeError, ValueError):
            raise ValueError(f"randomize[{key!r}] = {rng!r} is invalid: expected a range "
                             f"(low, high) of numbers ({RANDOMIZE_KEYS[key]})") from None
        if len(vals) != 2:
            raise ValueError(f"randomize[{key!r}] = {rng!r} is invalid: expected a range "
                             f"(low, high) of two numbers ({RANDOMIZE_KEYS[key]})")
        lo, hi = vals
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"randomize[{key!r}] = {rng!r} is invalid: bounds must be finite")
        if lo > hi:
            raise ValueError(f"randomize[{key!r}] = {rng!r} is an empty range: low {lo} > high "
                             f"{hi}; give (low, high) with low <= high")
        a, a_open, b, b_open = _LIMITS[key]
        bad = (lo <= a if a_open else lo < a) or (hi >= b if b_open else hi > b)
        if bad:
            lb, rb = ("(" if a_open else "["), (")" if b_open else "]")
            raise ValueError(f"randomize[{key!r}] = {rng!r} is unphysical: valid values lie in "
                             f"{lb}{a}, {b}{rb} ({RANDOMIZE_KEYS[key]})")
        out[key] = (lo, hi)
    return out


def sample(ranges: Mapping, rng) -> dict:
    """One value per key, uniform in its range (in the ranges' order)."""
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()}


class _Rough:
    """Task terrain plus seeded random roughness (a picklable height function)."""

    def __init__(self, base, rough):
        self.base, self.rough = base, rough

    def __call__(self, x, y):
        return self.base.surface(x, y) + self.rough.surface(x, y)


def sampled_soil(values: Mapping, params, terrain, rng, extent):
    """(params, terrain) of the soil that ``values`` (a :func:`sample`) asks
    for: the strength factors applied to ``params`` and, for
    ``terrain_amplitude``, roughness drawn from ``rng`` over ``extent``
    added to ``terrain``."""
    ch = {}
    if "k_phi_scale" in values:
        s = values["k_phi_scale"]
        if params.hardening == "power":
            ch["k_phi"] = params.k_phi * s
        else:
            ch["p0"] = params.p0 * s
    if "cohesion_scale" in values:
        ch["cohesion"] = params.cohesion * values["cohesion_scale"]
    if "friction_angle" in values:
        ch["friction_angle"] = values["friction_angle"]
    out = params.replace(**ch) if ch else params
    amp = values.get("terrain_amplitude")
    if amp:
        rough = _terrain.random(seed=int(rng.integers(2 ** 31)), rms=amp, wavelength=1.0,
                                extent=extent)
        terrain = _terrain.Terrain("rough_" + terrain.name, _Rough(terrain, rough),
                                   terrain.depth_source, dict(terrain.params, roughness_rms=amp))
    return out, terrain
