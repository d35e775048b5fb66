"""Studies: a sweep over vehicle designs, controls, soils and obstacles, run
on Ray (paper §5.3: "the influence of various factors on the
obstacle-climbing ability").

A study is a small TOML (or YAML) file::

    name = "marsokhod_step"
    [base]                        # every run's settings
    rover = "marsokhod"
    drive = "wheels_only"
    obstacle = "step"
    seconds = 12.0
    [grid]                        # swept: every combination is one run
    step_height = [0.06, 0.10, 0.14, 0.18]
    payload_x = [-0.3, 0.0, 0.3]
    [drive_args.peristaltic]      # a controller's own arguments (optional)
    lift = 0.8
    [plot]                        # the success map's axes (optional)
    x = "step_height"
    y = "payload_x"

Settings (SI units), each a ``base`` value or a ``grid`` list:

- vehicle: ``rover`` (a bundled name or an MJCF path) and every factor of
  :class:`mjsoil.vehicles.design.Design` (``payload``, ``payload_x``,
  ``wheelbase``, ``clearance``, ``wheel_radius``, ``wheel_width``,
  ``grousers``, ``tires``, ``tyre_stiffness``);
- control: ``drive`` (a controller of :mod:`mjsoil.vehicles.controllers`)
  and its arguments by name (``throttle``, ``lift``, ``assist``, ...), for
  every drive in ``base``/``grid`` or for one drive in ``drive_args.NAME``;
- soil and obstacle: ``soil`` (a preset), ``depth`` [m] of soil,
  ``obstacle`` = ``"flat"``, ``"step"`` (a bank of soil ``step_height`` [m]
  high, its edge ``step_x`` [m] ahead of the front wheels and ramped over
  ``step_ramp`` [m]) or ``"slope"`` (``slope`` [deg] uphill along +x from
  the start);
- run: ``goal`` [m] of forward progress that counts as success,
  ``seconds`` [s] the time limit, ``stuck_time`` [s] (a run ends ``stuck``
  after progressing under :data:`STUCK_PROGRESS` m in that long; a slow gait
  needs more than the default 3 s), ``cell`` [m], ``seed``.

Each run reports (see :func:`run_one`): ``success``, ``time_s`` to the
goal, ``distance_m`` (forward progress of the root body), ``energy_J``
(work of the actuators) and ``energy_per_m``, ``slip`` (1 - progress / the
rim's rolled distance, wheels averaged), ``sinkage_m`` (deepest soil
sinkage under any wheel), ``end`` (``goal``, ``stuck``, ``time``,
``edge``: near the soil's end, ``diverged``), ``wall_s``.

Results go to ``OUT/results.csv``, one row per run with every setting and
metric, appended as runs finish; a rerun skips the runs already in it (an
interrupted study resumes). Plots: ``success_map.png`` (success rate over
the two ``plot`` factors, other factors averaged) and ``energy.png``
(energy per metre against ``plot.x``).

Runs are Ray tasks: ``ray.init()`` on this machine by default (one worker
per core), or ``address`` to run the same study on a Ray cluster
(``mjsoil study FILE --address ray://HEAD:10001`` or ``auto``). Soil
kernels are compiled once per worker (NUMBA_CACHE_DIR is passed on).
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import pathlib
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from .. import _validate as v  # noqa: E402
from ..vehicles import design as _design  # noqa: E402

__all__ = ["Study", "load", "expand", "run_one", "run_study", "init_ray", "METRICS", "SETTINGS"]

#: settings a study may give (besides a controller's own arguments)
SCENE = ("rover", "drive", "soil", "depth", "obstacle", "step_height", "step_x", "step_ramp",
         "slope", "goal", "seconds", "stuck_time", "cell", "seed")
SETTINGS = SCENE + _design.FACTORS
DEFAULTS = dict(rover="rover4", drive="constant_drive", soil="dry_sand", depth=0.3,
                obstacle="flat", step_height=0.1, step_x=0.5, step_ramp=0.1, slope=0.0,
                goal=2.0, seconds=10.0, stuck_time=3.0, cell=0.02, seed=0,
                **{f: getattr(_design.Design(), f) for f in _design.FACTORS})
OBSTACLES = ("flat", "step", "slope")
#: units of the settings, for the plots' axes
UNITS = dict(depth="m", step_height="m", step_x="m", step_ramp="m", slope="deg", goal="m",
             seconds="s", stuck_time="s", cell="m", payload="kg", payload_x="m", clearance="m",
             wheel_radius="m", wheel_width="m", tyre_stiffness="N/m")
METRICS = ("success", "time_s", "distance_m", "energy_J", "energy_per_m", "slip", "sinkage_m",
           "end", "error", "wall_s")
#: a run is stuck when its root body progresses less than this [m] in
#: ``stuck_time`` seconds
STUCK_PROGRESS = 0.02
#: progress is checked this often [s] of simulated time
CHECK_PERIOD = 0.1


class Study:
    """A parsed study: ``name``, ``base`` settings, ``grid`` (factor ->
    list of values, in file order), ``drive_args`` (drive -> its own
    arguments) and ``plot`` axes."""

    def __init__(self, name: str, base: dict, grid: dict, plot: dict, drive_args=None):
        self.name, self.base, self.grid, self.plot = name, base, grid, plot
        self.drive_args = dict(drive_args or {})

    def __len__(self) -> int:
        return math.prod(len(vs) for vs in self.grid.values()) if self.grid else 1


def _parse_file(path: pathlib.Path) -> dict:
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ValueError(f"{path}: a YAML study needs pyyaml (pip install pyyaml), "
                             f"or write it as TOML") from None
        return yaml.safe_load(text) or {}
    import tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from None


def load(source) -> Study:
    """A :class:`Study` from a file path (``.toml``, ``.yaml``) or a dict
    with the same tables (``name``, ``base``, ``grid``, ``plot``)."""
    raw = source if isinstance(source, dict) else _parse_file(pathlib.Path(source))
    unknown = set(raw) - {"name", "base", "grid", "plot", "drive_args"}
    if unknown:
        raise ValueError(f"study: unknown table(s) {sorted(unknown)}; valid: name, base, grid, "
                         f"drive_args, plot")
    drive_args = {str(k): dict(a) for k, a in dict(raw.get("drive_args", {})).items()}
    name = str(raw.get("name", "study"))
    base, grid = dict(raw.get("base", {})), dict(raw.get("grid", {}))
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ValueError(f"study grid: {k} = {vals!r} is invalid: give a non-empty list")
        if k in base:
            raise ValueError(f"study: {k} is both in base and in grid")
    plot = dict(raw.get("plot", {}))
    for ax in ("x", "y"):
        if ax in plot and plot[ax] not in grid:
            raise ValueError(f"study plot: {ax} = {plot[ax]!r} is not a grid factor "
                             f"(grid: {', '.join(grid) or 'none'})")
    study = Study(name, base, grid, plot, drive_args)
    for s in expand(study):
        _check(s)                      # names and ranges fail here, before any run
    return study


def expand(study: Study) -> list[dict]:
    """Every run's full settings (defaults, then ``base``, then one grid
    combination), each with its ``key``: a hash of the settings, so that
    the same run is recognised when a study resumes."""
    keys = list(study.grid)
    runs = []
    for combo in itertools.product(*(study.grid[k] for k in keys)) if keys else [()]:
        s = {**DEFAULTS, **study.base, **dict(zip(keys, combo))}
        s.update(study.drive_args.get(s["drive"], {}))
        s["key"] = hashlib.sha1(json.dumps(s, sort_keys=True).encode()).hexdigest()[:16]
        runs.append(s)
    return runs


def _split(s: dict):
    """(scene, design, controller arguments) of one run's settings."""
    scene = {k: s[k] for k in SCENE}
    des = {k: s[k] for k in _design.FACTORS}
    ctl = {k: val for k, val in s.items() if k not in SETTINGS and k != "key"}
    return scene, _design.Design(**des), ctl


def _check(s: dict) -> None:
    from ..soil import presets
    from ..vehicles import controllers, rovers
    scene, _, ctl = _split(s)
    if scene["rover"] not in rovers.names() and not pathlib.Path(str(scene["rover"])).is_file():
        raise ValueError(f"study: unknown rover {scene['rover']!r}; valid: "
                         f"{', '.join(rovers.names())} or an MJCF path")
    if scene["drive"] not in controllers.names():
        raise ValueError(f"study: unknown drive {scene['drive']!r}; valid: "
                         f"{', '.join(controllers.names())}")
    presets.get(scene["soil"])
    v.choice("obstacle", scene["obstacle"], OBSTACLES)
    v.positive("seconds", scene["seconds"], "s")
    v.positive("cell", scene["cell"], "m")
    v.positive("goal", scene["goal"], "m")
    v.positive("depth", scene["depth"], "m")
    v.positive("stuck_time", scene["stuck_time"], "s")
    controllers.create(scene["drive"], **ctl)     # its own arguments, by name
    v.in_range("slope", scene["slope"], -45.0, 45.0, "deg")


def _terrain(scene: dict, x_front: float):
    from ..soil import terrain
    o, depth = scene["obstacle"], float(scene["depth"])
    if o == "step":
        return terrain.step(x0=x_front + float(scene["step_x"]), rise=float(scene["step_height"]),
                            width=float(scene["step_ramp"]), depth=depth)
    if o == "slope":
        return terrain.slope(float(scene["slope"]), depth=depth)
    return terrain.flat(depth=depth)


def run_one(settings: dict) -> dict:
    """Simulate one run of a study (settings as :func:`expand` gives them)
    and return its settings and metrics (see the module docstring). A soil
    that diverges ends the run with ``end = "diverged"`` and the error."""
    import mujoco
    from ..cosim.coupler import attach
    from ..soil.carpet import SoilDivergenceError
    from ..vehicles import controllers, rovers
    from .rollout import EDGE_STOP, place_on_terrain, plan_extent

    t_wall = time.perf_counter()
    scene, des, ctl_kw = _split(settings)
    np.random.seed(int(scene["seed"]))
    xml = _design.apply(scene["rover"], des)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    info = rovers.info(model)
    root = info.root_body_id
    mujoco.mj_forward(model, data)
    x_front = max(float(data.xpos[b][0]) for b in info.wheel_body_ids) + info.wheel_radius
    terr = _terrain(scene, x_front)
    place_on_terrain(model, data, terr)
    seconds, goal = float(scene["seconds"]), float(scene["goal"])
    extent = list(plan_extent(model, data, seconds, float(scene["cell"])))
    x0 = float(data.xpos[root][0])
    extent[1] = max(extent[1], x0 + goal + 2 * EDGE_STOP)
    soil = attach(model, data, preset=scene["soil"], terrain=terr, extent=extent,
                  cell=float(scene["cell"]), dims=2 if info.planar else 3)
    ctl = controllers.make(scene["drive"], model, **ctl_kw)
    dt = float(model.opt.timestep)
    per_check = max(1, int(round(CHECK_PERIOD / dt)))
    n_total = int(round(seconds / dt))
    spin = np.array([model.jnt_qposadr[j] for j in info.wheel_joint_ids], int)
    driven = np.array([a >= 0 for a in info.drive_actuator_ids], bool)
    q_spin0 = data.qpos[spin].copy()
    wheel_bodies = [sorted({int(model.geom_bodyid[g]) for g in gs} | {int(b)})
                    for gs, b in zip(info.wheel_geom_ids, info.wheel_body_ids)]
    xmax = soil.carpet.model.extent[1] - EDGE_STOP
    history = [(0.0, x0)]
    sink, end, error, t_goal = 0.0, "time", "", math.nan
    done = 0
    try:
        while done < n_total:
            k = min(per_check, n_total - done)
            if ctl.constant:
                data.ctrl[:] = ctl(data.time, model, data)
                soil.step(k)
            else:
                for _ in range(k):
                    data.ctrl[:] = ctl(data.time, model, data)
                    soil.step()
            done += k
            x = float(data.xpos[root][0])
            history.append((float(data.time), x))
            sink = max(sink, max(soil.sinkage_under(wb) for wb in wheel_bodies))
            if x - x0 >= goal:
                end, t_goal = "goal", float(data.time)
                break
            if x > xmax:
                end = "edge"
                break
            t = float(data.time)
            back = [xx for tt, xx in history if tt <= t - float(scene["stuck_time"]) + 1e-9]
            if back and x - back[-1] < STUCK_PROGRESS:
                end = "stuck"
                break
    except SoilDivergenceError as e:
        end, error = "diverged", str(e).splitlines()[0][:200]
    progress = float(data.xpos[root][0]) - x0
    rolled = (data.qpos[spin] - q_spin0)[driven] * info.wheel_radius if driven.any() else np.zeros(1)
    roll = float(np.mean(rolled))
    slip = 1.0 - progress / roll if abs(roll) > 1e-3 else math.nan
    energy = float(soil.motor_work)
    metrics = dict(success=end == "goal", time_s=t_goal, distance_m=progress, energy_J=energy,
                   energy_per_m=energy / progress if progress > 0.05 else math.nan, slip=slip,
                   sinkage_m=sink, end=end, error=error, wall_s=time.perf_counter() - t_wall)
    return {**settings, **metrics}


# ------------------------------------------------------------------------ driver
def _columns(study: Study) -> list[str]:
    extra = sorted(k for k in {*study.base, *study.grid,
                               *(k for a in study.drive_args.values() for k in a)}
                   if k not in SETTINGS)
    return ["key", *SETTINGS, *extra, *METRICS]


def _read_done(path: pathlib.Path, columns: list[str]) -> dict[str, dict]:
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        r = csv.DictReader(f)
        if r.fieldnames != columns:
            raise ValueError(f"{path} holds another study's results (its columns differ): "
                             f"give another --out or delete it")
        return {row["key"]: row for row in r}


def _fmt(x):
    if isinstance(x, float):
        return "" if math.isnan(x) else repr(x)
    return x


def init_ray(address: str | None = None, workers: int | None = None, python_path=()):
    """Start (or join) Ray the way studies do: a local Ray with ``workers``
    CPUs (None: all cores) or the cluster at ``address`` (``auto``,
    ``ray://HEAD:10001``); the workers get this process's NUMBA_CACHE_DIR,
    MUJOCO_GL and PYTHONPATH (with ``python_path`` folders put first, for
    modules outside the package such as ``train/``). Returns the ``ray``
    module. Whoever starts a local Ray shuts it down (``ray.shutdown()``)."""
    try:
        import ray
    except ImportError:
        raise ValueError("mjsoil study runs on Ray: pip install 'mjsoil[study]' "
                         "(or pip install ray)") from None
    if workers is not None:
        v.positive_int("workers", workers)
    env = {k: os.environ[k] for k in ("NUMBA_CACHE_DIR", "MUJOCO_GL", "PYTHONPATH")
           if k in os.environ}
    paths = [str(pathlib.Path(q).resolve()) for q in python_path]
    if paths:
        env["PYTHONPATH"] = os.pathsep.join(paths + ([env["PYTHONPATH"]] if "PYTHONPATH" in env
                                                      else []))
    kw = dict(address=address) if address else dict(num_cpus=workers)
    ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": env}, **kw)
    return ray


def run_study(study, out, *, address: str | None = None, workers: int | None = None,
              progress: bool = True) -> list[dict]:
    """Run ``study`` (a :class:`Study`, a file or a dict) on Ray, appending
    each finished run to ``out/results.csv`` and skipping the runs already
    there; then draw the plots. ``address``: a Ray cluster (None: a local
    Ray with ``workers`` CPUs, default all cores). Returns every run's row
    (as read back from the CSV: strings)."""
    study = study if isinstance(study, Study) else load(study)
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.csv"
    columns = _columns(study)
    done = _read_done(path, columns)
    runs = [s for s in expand(study) if s["key"] not in done]
    if runs:
        ray = init_ray(address, workers)
        task = ray.remote(num_cpus=1)(run_one)
        pending = [task.remote(s) for s in runs]
        bar = None
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=len(runs) + len(done), initial=len(done), unit="run",
                       desc=study.name, dynamic_ncols=True)
        new = not path.exists()
        try:
            with path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=columns, restval="")
                if new:
                    w.writeheader()
                while pending:
                    ready, pending = ray.wait(pending, num_returns=1)
                    row = ray.get(ready[0])
                    w.writerow({k: _fmt(row.get(k, "")) for k in columns})
                    f.flush()
                    if bar is not None:
                        bar.update()
                        bar.set_postfix_str(f"last: {row['end']} {row['distance_m']:.2f} m")
        finally:
            if bar is not None:
                bar.close()
            if address is None:
                ray.shutdown()
    rows = list(_read_done(path, columns).values())
    plot(study, rows, out)
    return rows


def _num(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _label(key: str) -> str:
    return f"{key} [{UNITS[key]}]" if key in UNITS else key


def _mean(vals) -> float:
    """Mean of the finite values (NaN if none)."""
    vals = [x for x in vals if math.isfinite(x)]
    return float(np.mean(vals)) if vals else math.nan


def plot(study: Study, rows: list[dict], out) -> list[pathlib.Path]:
    """``success_map.png`` (success rate over the plot's x and y factors)
    and ``energy.png`` (energy per metre against x, a line per y); needs
    ``plot.x`` (and ``plot.y`` for the map). Returns the files written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = pathlib.Path(out)
    xk, yk = study.plot.get("x"), study.plot.get("y")
    if not xk:
        return []
    written = []
    xs = study.grid[xk]
    ys = study.grid[yk] if yk else [None]

    def sel(xv, yv):
        return [r for r in rows if r[xk] == str(xv) and (yk is None or r[yk] == str(yv))]

    rate = np.array([[_mean([float(r["success"] == "True") for r in sel(xv, yv)])
                      for xv in xs] for yv in ys])
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    im = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(xs)), [str(x) for x in xs])
    ax.set_yticks(range(len(ys)), [str(y) for y in ys])
    ax.set_xlabel(_label(xk))
    ax.set_ylabel(_label(yk) if yk else "")
    for (j, i), val in np.ndenumerate(rate):
        ax.text(i, j, "-" if np.isnan(val) else f"{val:.2f}", ha="center", va="center", fontsize=8)
    fig.colorbar(im, label="success rate")
    ax.set_title(f"{study.name}: success")
    fig.tight_layout()
    written.append(out / "success_map.png")
    fig.savefig(written[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    xpos = [float(x) for x in xs] if numeric else list(range(len(xs)))
    for yv in ys:
        e = [_mean([_num(r["energy_per_m"]) for r in sel(xv, yv)]) for xv in xs]
        ax.plot(xpos, e, "o-", label=f"{yk} = {yv}" if yk else None)
    if not numeric:
        ax.set_xticks(xpos, [str(x) for x in xs])
    ax.set_xlabel(_label(xk))
    ax.set_ylabel("energy per metre of progress [J/m]")
    ax.set_title(f"{study.name}: energy")
    if yk:
        ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(out / "energy.png")
    fig.savefig(written[-1])
    plt.close(fig)
    return written
