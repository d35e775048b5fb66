"""Natural ground profiles for the soil: surface height and loose-soil depth.

A :class:`Terrain` gives, at any horizontal position ``(x, y)`` [m], the height
``z_s`` [m] of the loose-soil surface at rest and the depth ``d`` [m] >= 0 of
loose soil above the rigid substratum, whose height is ``z_s - d``. Depth may
fall to zero where the subsoil rock comes to the surface (DESIGN.md §2.3).
Evaluation is plain vectorised numpy: it runs once, when the soil grid is built.
"""
from __future__ import annotations

import copy
import inspect
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .. import _validate as v

__all__ = ["Terrain", "DepthMap", "flat", "slope", "step", "ridges", "bumps",
           "random", "heightmap", "names", "get"]

_Fn = Callable[[np.ndarray, np.ndarray], Any]
_FILE_TYPES = (".npy", ".png", ".jpg", ".jpeg")


# --- grids: loading, checks, bilinear interpolation --------------------------------

def _xy(x, y) -> tuple[np.ndarray, np.ndarray]:
    return tuple(np.broadcast_arrays(v.finite_array("x", x), v.finite_array("y", y)))


def _extent(name: str, extent) -> tuple[float, float, float, float]:
    vals = tuple(extent) if np.ndim(extent) == 1 else ()
    if len(vals) != 4:
        raise ValueError(f"{name} = {extent!r} is invalid: expected (xmin, xmax, ymin, ymax) [m]")
    xmin, xmax, ymin, ymax = (v.finite(f"{name}[{i}]", e) for i, e in enumerate(vals))
    for lo, hi, a in ((xmin, xmax, "x"), (ymin, ymax, "y")):
        if lo >= hi:
            raise ValueError(f"{name} = {extent!r} is invalid: {a}min = {lo} >= {a}max = {hi}; "
                             f"valid range is {a}min < {a}max")
    return xmin, xmax, ymin, ymax


def _load(name: str, data) -> np.ndarray:
    """A 2-D grid (rows along y from ymin, columns along x from xmin), from an array,
    a ``.npy`` file or a grayscale image (0..255 -> 0..1)."""
    if isinstance(data, (str, os.PathLike)):
        path = os.fspath(data)
        suffix = os.path.splitext(path)[1].lower()
        if suffix not in _FILE_TYPES:
            raise ValueError(f"{name} = {path!r}: unsupported file type {suffix!r}; "
                             f"valid: {', '.join(_FILE_TYPES)}")
        try:
            if suffix == ".npy":
                data = np.load(path, allow_pickle=False)
            else:
                from PIL import Image
                with Image.open(path) as im:
                    # An image's first row is its top: flip so that the picture is the
                    # ground seen from above with +y up (row 0 of the grid at ymin).
                    data = np.flipud(np.asarray(im.convert("L"), dtype=float) / 255.0)
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{name} = {path!r}: cannot read the file ({exc})") from None
    try:
        a = np.array(data, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 2-D array of numbers or a file path, got {data!r}") from None
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 2:
        raise ValueError(f"{name} has shape {a.shape}: valid is a 2-D array (rows along y, "
                         f"columns along x) of at least 2 x 2")
    return a


def _check_nodes(name: str, a: np.ndarray, extent, minimum: float | None = None) -> None:
    bad = ~np.isfinite(a) if minimum is None else ~(np.isfinite(a) & (a >= minimum))
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        xmin, xmax, ymin, ymax = extent
        x = xmin + j * (xmax - xmin) / (a.shape[1] - 1)
        y = ymin + i * (ymax - ymin) / (a.shape[0] - 1)
        valid = "finite" if minimum is None else f"finite and >= {minimum}"
        raise ValueError(f"{name} = {float(a[i, j])!r} at row {i}, column {j} (x = {x:.6g} m, "
                         f"y = {y:.6g} m) is invalid: valid values are {valid}")


def _bilinear(a: np.ndarray, extent, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    xmin, xmax, ymin, ymax = extent
    ny, nx = a.shape
    # Fractional node indices, clamped: outside the extent the edge value holds.
    u = np.clip((x - xmin) / (xmax - xmin) * (nx - 1), 0.0, nx - 1)
    w = np.clip((y - ymin) / (ymax - ymin) * (ny - 1), 0.0, ny - 1)
    i = np.minimum(u.astype(int), nx - 2)
    j = np.minimum(w.astype(int), ny - 2)
    s, t = u - i, w - j
    return ((a[j, i] * (1 - s) + a[j, i + 1] * s) * (1 - t)
            + (a[j + 1, i] * (1 - s) + a[j + 1, i + 1] * s) * t)


def _grid_info(a: np.ndarray, extent) -> dict:
    return {"shape": list(a.shape), "extent": list(extent), "min": float(a.min()), "max": float(a.max())}


@dataclass(frozen=True, eq=False)
class DepthMap:
    """Loose-soil depth [m] on a regular grid: ``data`` is a 2-D array (rows along y,
    columns along x, every value >= 0) or a ``.npy``/image path, over
    ``extent = (xmin, xmax, ymin, ymax)`` [m]; bilinear, clamped outside."""
    data: Any
    extent: tuple

    def __post_init__(self):
        ext = _extent("extent", self.extent)
        a = _load("depth map data", self.data)
        _check_nodes("depth map data", a, ext, minimum=0.0)
        object.__setattr__(self, "data", a)
        object.__setattr__(self, "extent", ext)

    def __call__(self, x, y) -> np.ndarray:
        return _bilinear(self.data, self.extent, *_xy(x, y))

    def describe(self) -> dict:
        return {"type": "depthmap", **_grid_info(self.data, self.extent)}


def _depth_source(depth):
    if isinstance(depth, DepthMap) or callable(depth):
        return depth
    return v.nonnegative("depth", depth, "m")


# --- the terrain ---------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Terrain:
    """A ground profile: ``surface(x, y)`` -> z_s [m], ``depth(x, y)`` -> d [m] >= 0.

    ``height_fn`` maps broadcast float arrays x, y [m] to z_s [m]; ``depth_source``
    is a float [m], a :class:`DepthMap` or a callable ``(x, y) -> d`` [m] (checked
    at each evaluation); ``params`` is the JSON-friendly description."""
    name: str
    height_fn: _Fn = field(repr=False)
    depth_source: Any = 0.3
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "depth_source", _depth_source(self.depth_source))

    def surface(self, x, y) -> np.ndarray:
        """Surface height z_s [m] at x, y [m] (numpy broadcasting)."""
        x, y = _xy(x, y)
        return np.array(np.broadcast_to(self.height_fn(x, y), x.shape), dtype=float)

    def depth(self, x, y) -> np.ndarray:
        """Loose-soil depth d [m] >= 0 at x, y [m]; substratum height is z_s - d."""
        x, y = _xy(x, y)
        src = self.depth_source
        if isinstance(src, float):
            return np.full(x.shape, src)
        d = np.array(np.broadcast_to(np.asarray(src(x, y), dtype=float), x.shape))
        bad = ~(np.isfinite(d) & (d >= 0.0))
        if bad.any():
            k = tuple(np.argwhere(bad)[0])
            raise ValueError(f"depth = {float(d[k])!r} m returned by {_fn_name(src)} at (x = {x[k]:.6g} m, "
                             f"y = {y[k]:.6g} m) is invalid: valid range is [0, inf)")
        return d

    def sample(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(surface z_s [m], depth d [m]) at x, y [m]."""
        return self.surface(x, y), self.depth(x, y)

    def substratum(self, x, y) -> np.ndarray:
        """Height of the rigid substratum z_s - d [m]."""
        return np.subtract(*self.sample(x, y))

    def with_depth(self, depth) -> "Terrain":
        """Same surface, new depth: float [m] | callable (x, y) -> d [m] | DepthMap."""
        return replace(self, depth_source=depth)

    def describe(self) -> dict:
        """JSON-friendly description: name, parameters, depth."""
        src = self.depth_source
        d = (src if isinstance(src, float) else src.describe() if isinstance(src, DepthMap)
             else {"type": "callable", "function": _fn_name(src)})
        return {"name": self.name, **copy.deepcopy(self.params), "depth": d}


def _fn_name(fn) -> str:
    return getattr(fn, "__qualname__", type(fn).__name__)


# --- built-in profiles ---------------------------------------------------------------

def _direction(azimuth_deg) -> tuple[float, float]:
    """Horizontal unit vector of the direction of travel (azimuth 0 = +x, 90 = +y)."""
    az = math.radians(v.finite("azimuth_deg", azimuth_deg))
    return math.cos(az), math.sin(az)


def flat(height=0.0, depth=0.3) -> Terrain:
    """Level ground at ``height`` [m] with loose-soil ``depth`` [m]."""
    h = v.finite("height", height)
    return Terrain("flat", lambda x, y: h, depth, {"height": h})


def slope(angle_deg, azimuth_deg=0.0, origin=(0.0, 0.0), height=0.0, depth=0.3) -> Terrain:
    """A plane inclined by ``angle_deg`` [deg] in (-80, 80), rising along the azimuth
    [deg] (0 = +x), through ``origin`` (x, y) [m] at ``height`` [m]; ``depth`` [m]."""
    a = v.in_range("angle_deg", angle_deg, -80.0, 80.0, "deg", lo_open=True, hi_open=True)
    ux, uy = _direction(azimuth_deg)
    if np.shape(origin) != (2,):
        raise ValueError(f"origin = {origin!r} is invalid: expected (x, y) [m]")
    ox, oy = (v.finite(f"origin[{i}]", o) for i, o in enumerate(origin))
    h, g = v.finite("height", height), math.tan(math.radians(a))
    return Terrain("slope", lambda x, y: h + g * ((x - ox) * ux + (y - oy) * uy), depth,
                   {"angle_deg": a, "azimuth_deg": float(azimuth_deg), "origin": [ox, oy],
                    "height": h})


def step(x0=1.0, rise=0.1, width=0.0, azimuth_deg=0.0, height=0.0, depth=0.3) -> Terrain:
    """A step of ``rise`` [m] (negative = drop) at distance ``x0`` [m] from the origin
    along the azimuth [deg]; ``width`` [m] >= 0 spreads it over a smoothstep ramp
    centred on x0 (0 = sharp, the upper level starting at x0). Base ``height`` [m]."""
    x0, r = v.finite("x0", x0), v.finite("rise", rise)
    w, h = v.nonnegative("width", width, "m"), v.finite("height", height)
    ux, uy = _direction(azimuth_deg)

    def fn(x, y):
        s = x * ux + y * uy
        if w == 0.0:
            return h + r * (s >= x0)
        t = np.clip((s - x0) / w + 0.5, 0.0, 1.0)
        return h + r * t * t * (3.0 - 2.0 * t)  # C1 ramp: no slope jump at either edge

    return Terrain("step", fn, depth, {"x0": x0, "rise": r, "width": w,
                                       "azimuth_deg": float(azimuth_deg), "height": h})


def climb_step(x_start=0.0, depth=0.3) -> Terrain:
    """The climbing scene's soil step (the env's ``climb`` tasks, the
    speed-against-error sweep): 0.12 m high, a 0.10 m C1 ramp centred 1.0 m
    ahead of ``x_start`` [m], ``depth`` [m] of soil (a number or a
    function of x, y [m])."""
    return step(x0=x_start + 1.0, rise=0.12, width=0.10, depth=depth)


def ridges(wavelength=0.5, amplitude=0.05, azimuth_deg=0.0, height=0.0, depth=0.3) -> Terrain:
    """Sinusoidal ridges across the direction of travel (azimuth [deg]): crests at
    multiples of ``wavelength`` [m] along it, ``amplitude`` [m] (crest to trough 2x)."""
    lam, amp = v.positive("wavelength", wavelength, "m"), v.finite("amplitude", amplitude)
    ux, uy, h = *_direction(azimuth_deg), v.finite("height", height)
    k = 2.0 * math.pi / lam
    return Terrain("ridges", lambda x, y: h + amp * np.cos(k * (x * ux + y * uy)), depth,
                   {"wavelength": lam, "amplitude": amp, "azimuth_deg": float(azimuth_deg),
                    "height": h})


def _per_bump(name: str, value, n: int, check) -> list[float]:
    vals = np.atleast_1d(np.asarray(value, dtype=object))
    if vals.ndim != 1 or len(vals) not in (1, n):
        raise ValueError(f"{name} = {value!r} is invalid: expected a number or {n} numbers")
    return [check(name, e) for e in np.broadcast_to(vals, (n,))]


def bumps(centers, radius, amplitude, height=0.0, depth=0.3) -> Terrain:
    """Raised-cosine bumps: ``centers`` (n, 2) [m], ``radius`` [m] > 0 (support; the
    ground is untouched beyond it), ``amplitude`` [m] at the centre (negative = pit);
    radius and amplitude are one value or one per bump. Overlapping bumps add."""
    c = np.asarray(centers, dtype=float)
    c = c[None] if c.shape == (2,) else c
    if c.ndim != 2 or c.shape[1] != 2 or len(c) == 0:
        raise ValueError(f"centers has shape {np.shape(centers)}: valid is (n, 2) with n >= 1")
    c = v.finite_array("centers", c)
    rad = _per_bump("radius", radius, len(c), lambda n, e: v.positive(n, e, "m"))
    amp = _per_bump("amplitude", amplitude, len(c), v.finite)
    h = v.finite("height", height)

    def fn(x, y):
        z = np.full(x.shape, h)
        for (cx, cy), R, A in zip(c, rad, amp):
            r = np.hypot(x - cx, y - cy)
            z += np.where(r < R, 0.5 * A * (1.0 + np.cos(np.pi * np.minimum(r / R, 1.0))), 0.0)
        return z

    return Terrain("bumps", fn, depth, {"centers": c.tolist(), "radius": rad,
                                        "amplitude": amp, "height": h})


_RANDOM_MODES = 64
_MAX_NODES = 4096 * 4096


def random(seed=0, rms=0.03, wavelength=1.0, extent=(-10, 10, -10, 10), height=0.0,
           depth=0.3, resolution=None) -> Terrain:
    """Seeded natural ground: a sum of 64 random-phase Fourier modes with wavelengths
    spread an octave either side of ``wavelength`` [m] (amplitude proportional to the
    wavelength, so long undulations dominate), mean ``height`` [m] and rms height
    ``rms`` [m] over ``extent`` (xmin, xmax, ymin, ymax) [m]. ``resolution`` [m]:
    sample it on a grid of that spacing over the extent and interpolate bilinearly
    (clamped outside); None evaluates the modes exactly everywhere. Same seed, same
    bits."""
    seed = v.positive_int("seed", seed, minimum=0)
    rms, lam = v.nonnegative("rms", rms, "m"), v.positive("wavelength", wavelength, "m")
    ext, h = _extent("extent", extent), v.finite("height", height)
    rng = np.random.default_rng(seed)
    lam_i = lam * 2.0 ** rng.uniform(-1.0, 1.0, _RANDOM_MODES)
    theta = rng.uniform(0.0, np.pi, _RANDOM_MODES)
    phase = rng.uniform(0.0, 2.0 * np.pi, _RANDOM_MODES)
    modes = list(zip(lam_i / lam, 2 * np.pi / lam_i * np.cos(theta),
                     2 * np.pi / lam_i * np.sin(theta), phase))

    def field_(x, y):
        z = np.zeros(np.broadcast(x, y).shape)
        for a, kx, ky, p in modes:
            z += a * np.cos(kx * x + ky * y + p)
        return z

    xmin, xmax, ymin, ymax = ext
    if resolution is None:
        # Normalisation grid: 8 points a wavelength, 33..257 a side.
        nx, ny = (int(np.clip(math.ceil(8 * L / lam) + 1, 33, 257)) for L in (xmax - xmin, ymax - ymin))
    else:
        res = v.positive("resolution", resolution, "m")
        nx, ny = (max(2, round(L / res) + 1) for L in (xmax - xmin, ymax - ymin))
        if nx * ny > _MAX_NODES:
            raise ValueError(f"resolution = {resolution!r} m gives a {ny} x {nx} grid over the extent: "
                             f"valid is at most {_MAX_NODES} nodes")
    g = field_(np.linspace(xmin, xmax, nx)[None, :], np.linspace(ymin, ymax, ny)[:, None])
    mean, std = g.mean(), g.std()
    scale = rms / std if std > 0.0 else 0.0
    if resolution is None:
        fn = lambda x, y: h + scale * (field_(x, y) - mean)
    else:
        grid = h + scale * (g - mean)
        fn = lambda x, y: _bilinear(grid, ext, x, y)
    return Terrain("random", fn, depth, {"seed": seed, "rms": rms, "wavelength": lam,
                                         "extent": list(ext), "height": h,
                                         "resolution": None if resolution is None else res})


def heightmap(data, extent, z_scale=1.0, height=0.0, depth=0.3) -> Terrain:
    """Ground from a grid: ``data`` is a 2-D array (rows along y from ymin, columns along
    x from xmin) or a ``.npy`` path or a ``.png``/``.jpg`` path (grayscale 0..255 -> 0..1,
    picture seen from above with +y up); z_s = ``height`` + ``z_scale`` * data [m] over
    ``extent`` (xmin, xmax, ymin, ymax) [m]. Bilinear; clamped to the edge outside."""
    ext, zs, h = _extent("extent", extent), v.finite("z_scale", z_scale), v.finite("height", height)
    a = _load("data", data)
    _check_nodes("data", a, ext)
    source = os.fspath(data) if isinstance(data, (str, os.PathLike)) else "array"
    return Terrain("heightmap", lambda x, y: h + zs * _bilinear(a, ext, x, y), depth,
                   {"source": source, **_grid_info(a, ext), "z_scale": zs, "height": h})


# --- registry ------------------------------------------------------------------------

_BUILDERS = {"flat": flat, "slope": slope, "step": step, "ridges": ridges, "bumps": bumps,
             "random": random, "heightmap": heightmap}
# The parameter that "name:value" sets.
_STRING_ARG = {"flat": "height", "slope": "angle_deg", "step": "rise", "ridges": "amplitude",
               "bumps": "amplitude", "random": "seed", "heightmap": "z_scale"}


def names() -> list[str]:
    """Names of the built-in profiles."""
    return list(_BUILDERS)


def get(name, **kwargs) -> Terrain:
    """A Terrain from a Terrain (returned as is), a name and keyword arguments, or a
    string ``"name:value"`` setting one parameter: ``slope:15`` (angle_deg),
    ``step:0.1`` (rise [m]), ``ridges:0.05`` (amplitude [m]), ``random:3`` (seed),
    ``flat:h`` (height [m]), ``bumps:a`` (amplitude [m]), ``heightmap:s`` (z_scale)."""
    if isinstance(name, Terrain):
        if kwargs:
            raise ValueError(f"terrain: keyword arguments {sorted(kwargs)} given with a Terrain")
        return name
    if not isinstance(name, str):
        raise ValueError(f"terrain must be a Terrain or a name, got {name!r}; valid: {', '.join(names())}")
    key, sep, arg = name.partition(":")
    key = v.choice("terrain", key.strip().lower(), names())
    if sep:
        p = _STRING_ARG[key]
        if p in kwargs:
            raise ValueError(f"terrain {name!r} sets {p}, which is also given as a keyword")
        try:
            kwargs[p] = int(arg) if p == "seed" else float(arg)
        except ValueError:
            kind = "an integer" if p == "seed" else "a number"
            raise ValueError(f"terrain {name!r}: {p} must be {kind}, got {arg!r}") from None
    sig = inspect.signature(_BUILDERS[key])
    try:
        sig.bind(**kwargs)
    except TypeError as exc:
        raise ValueError(f"terrain {key!r}: {exc}; parameters: {', '.join(sig.parameters)}") from None
    return _BUILDERS[key](**kwargs)
