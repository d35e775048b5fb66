"""Speed against error (issue #12 item 1): ``mjsoil tradeoff``.

Four scenes, each a real MuJoCo model through :func:`mjsoil.attach`:

``wheel``   the single-wheel rig of :mod:`mjsoil.validation.wheel` (dry sand,
            D = 0.5 m, b = 0.15 m, Bekker's 25 mm load), loaded
            quasi-statically (support faded over 1.5 s, 0.5 s settle), then
            driven at 20 % slip at 0.2 m/s. Metrics: sinkage, measured slip,
            drawbar pull per load (DP/W), rut profile along the track.
``rover``   rover4 on dry sand, constant throttle 0.6 for 10 s (quick 3 s).
            Metrics: distance, mean wheel slip, rut depth under the wheels,
            rut profile across the track.
``climb``   marsokhod at full throttle over the 12 cm soil step of the env's
            ``climb`` task (:func:`mjsoil.soil.terrain.climb_step`), 8 s
            (quick 4 s). Metrics: distance, time to reach the task's goal
            (2 m ahead; success = reached).
``paper``   the paper's refined scene (bench/bench_paper_scene.py: rover4 on
            a 2.7 m square at the paper's 0.1 m cells, step 1/600 s, the
            175 x 175 refinement surface at 150 Hz). Metrics: the visible
            rut profile across the track (refinement surface when on) and its
            depth.

Settings (:class:`Setting`): the cell (5, 4, 2, 1, 0.7, 0.5 cm; the finest
is each scene's converged reference, shown converged by the 0.7 cm run),
and one factor at a time around the default (2 cm, the scene's step, the
stability bound's substeps, the default margin, float64, no refinement):
physics step, substeps (x2, x4), margin (fixed 0, 1, 4, 16 cells and the
default (2, 8)), float32, refinement on.

Errors: relative to the scene's converged reference: ``|m - m_ref| /
scale`` with scale ``|m_ref|`` (sinkage, distance, time, slip) or the load
(drawbar pull: DP/W), and for profiles the RMS difference over the reference
rut's depth. Cost: thread CPU time (``time.thread_time``) per simulated
second of the stepping loop (the compiled soil step runs in the calling
thread, so other processes on a shared machine do not inflate it), and the
wall time per simulated second beside it (contention shows there).
Runs go serially in this process, or as Ray tasks with ``workers > 1`` (each
task measures its own thread time, so Ray's parallelism does not distort the
cost).

Output: ``speed_vs_error.md`` (tables, the cheapest setting within 1, 2, 5,
10 %), one log-log Pareto PNG per metric, ``tradeoff_runs.json`` (every run)
in the output folder, and the dimensionless accuracy table that
``attach(accuracy=)`` reads (:mod:`mjsoil.cosim.accuracy`).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from ..cosim import accuracy as _acc
from ..cosim.coupler import MARGIN_CELLS, attach
from ..soil import terrain as _terrain
from ..soil.carpet import SoilDivergenceError
from ..vehicles import rovers
from ..vehicles.controllers import make

G = 9.81
SCENES = ("wheel", "rover", "climb", "paper")
#: cells of the sweep [m]; the finest is the reference, 0.7 cm shows it converged
CELLS = (0.05, 0.04, 0.02, 0.01, 0.007, 0.005)
CELLS_QUICK = (0.05, 0.04, 0.02)
DEFAULT_CELL = 0.02
#: scenes whose outcome is a threshold (over the step or stalled): measured
#: and reported, but left out of the accuracy table, which they would make
#: meaningless (the marsokhod climb does not converge in cell size: its
#: 0.7 cm run differs from the 0.5 cm reference by 36 %, the 2 cm by 8 %)
THRESHOLD_SCENES = ("climb",)


@dataclass(frozen=True)
class Setting:
    """One run's numerical settings. ``cell`` [m]; ``dt`` [s] the physics step
    (None: the scene's own); ``sub``: soil substeps as a multiple (>= 1) of
    the stability bound's count; ``margin``: ``margin_cells`` (None: the
    coupler's default); ``dtype``: "float64" or "float32"; ``refinement``:
    the paper's refinement surface on."""
    cell: float = DEFAULT_CELL
    dt: float | None = None
    sub: int = 1
    margin: int | tuple | None = None
    dtype: str = "float64"
    refinement: bool = False
    #: ``attach(accuracy=)`` picks cell and margin (``cell`` is then ignored)
    accuracy: float | None = None

    def label(self) -> str:
        parts = ([f"accuracy {self.accuracy:g}"] if self.accuracy is not None
                 else [f"cell {self.cell * 100:g} cm"])
        if self.dt is not None:
            parts.append(f"dt {self.dt * 1e3:g} ms")
        if self.sub != 1:
            parts.append(f"substeps x{self.sub}")
        if self.margin is not None:
            parts.append(f"margin {self.margin}")
        if self.dtype != "float64":
            parts.append(self.dtype)
        if self.refinement:
            parts.append("refinement")
        return ", ".join(parts)


def _attach(m, d, s: Setting, **kw):
    if s.refinement and "refinement" not in kw:
        kw["refinement"] = True
    if s.accuracy is not None:
        kw["accuracy"] = s.accuracy
    else:
        kw["cell"] = s.cell
    soil = attach(m, d, margin_cells=s.margin,
                  dtype=np.float32 if s.dtype == "float32" else np.float64, **kw)
    if s.sub != 1:
        _acc.set_substeps(soil, soil.substeps * s.sub)
    # one physics step before the clock starts: it compiles (or loads) the
    # soil kernels for this dtype and these options, a one-off cost
    soil.step()
    return soil


class _Clock:
    """Thread CPU time and wall time of the stepping loop only (the first
    physics step, taken in :func:`_attach`, is not counted)."""

    def __init__(self):
        self.cpu = self.wall = 0.0

    def __enter__(self):
        self._c, self._w = time.thread_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu += time.thread_time() - self._c
        self.wall += time.perf_counter() - self._w


# ------------------------------------------------------------------ scenes
def scene_wheel(s: Setting, quick=False, *, diameter=0.5, width=0.15, load=None, slip=0.2,
                speed=0.2, travel=None, preset="dry_sand"):
    """The driven single wheel (see the module docstring); ``load`` [N]
    (None: the one that sinks Bekker's rolling wheel 25 mm)."""
    from ..validation import wheel as vw
    travel = travel if travel is not None else (0.4 if quick else 0.8)
    kw = dict(cell=s.cell, diameter=diameter, width=width, speed=speed, travel=travel)
    if load is not None:
        kw.update(load=load, wheel_mass=float(f"{0.2 * load / G:.3g}"))
    rig = vw.rig_for(preset, **kw)
    m = mujoco.MjModel.from_xml_string(vw.rig_xml(rig, driven=True))
    dt = s.dt if s.dt is not None else vw.DT
    m.opt.timestep = dt
    d = mujoco.MjData(m)
    r, V, L, W = rig.radius, rig.speed, rig.travel, rig.load
    wid, aid = m.body("wheel").id, m.body("axle").id
    d.xfrc_applied[aid, 2] = W            # held up during the untimed first step
    soil = _attach(m, d, s, preset=preset, dims=2, width=rig.width,
                   extent=(-0.3 - r, L + 0.3 + r))
    car = soil.carpet
    qx, qz = m.joint("cart_x").qposadr[0], m.joint("axle_z").qposadr[0]
    vx, vs = m.joint("cart_x").dofadr[0], m.joint("spin").dofadr[0]
    clock = _Clock()
    n_load = int(round(vw.T_LOAD / dt))
    n_set = int(round(vw.T_SETTLE / dt))
    omega = V / (r * (1.0 - slip))
    n_pass = int(round(L / V / dt))
    n_ramp = int(round(vw.T_RAMP / dt))
    steady0 = int((1.0 - vw.STEADY) * n_pass)
    x_rest = car.model.x
    surf0 = None
    acc = []
    with clock:
        for k in range(n_load + n_set):
            d.xfrc_applied[aid, 2] = W * max(0.0, 1.0 - k / n_load)
            soil.step()
        d.xfrc_applied[aid, 2] = 0.0
        surf0 = car.surface()[0].copy()
        for k in range(n_pass):
            ramp = min(1.0, (k + 1) / n_ramp)
            d.ctrl[0] = V * ramp
            d.ctrl[1] = omega * ramp
            soil.step()
            if k >= steady0:
                xc = float(d.qpos[qx])
                zc = r + float(d.qpos[qz])
                acc.append((soil.wrench_body[wid, 0], float(np.interp(xc, x_rest, surf0))
                            - (zc - r), float(d.qvel[vx]), float(d.qvel[vs])))
    a = np.array(acc)
    sim = (n_load + n_set + n_pass) * dt      # timed; the first step is not
    mid = (x_rest > 0.15 * L) & (x_rest < 0.6 * L)
    st = car.state
    px = np.linspace(0.15 * L, 0.6 * L, 91)
    prof = np.interp(px, x_rest, surf0 - car.surface()[0])
    return dict(
        metrics=dict(sinkage=float(a[:, 1].mean()),
                     slip=float(1.0 - a[:, 2].mean() / (r * a[:, 3].mean())),
                     dp_per_load=float(a[:, 0].mean() / W)),
        scales=dict(sinkage=None, slip=None, dp_per_load=1.0),
        profiles=dict(rut_profile=(px.tolist(), prof.tolist())),
        soil=dict(soil_speed=float(np.sqrt((st.vel ** 2).sum(axis=0)).max()),
                  soil_slip=float(st.slip.max()),
                  depth_left=float((car.surface() - car.model.substratum).min()),
                  rut_mid=float(np.mean(surf0[mid] - car.surface()[0][mid]))),
        length=r, sim_s=sim, cpu_s=clock.cpu, wall_s=clock.wall, substeps=soil.substeps,
        dt=dt, cell=soil.carpet.model.dx, accuracy=soil.report.get("accuracy"))


def _rover_run(name, s: Setting, seconds, throttle, extent, terrain=None, dt=None,
               goal_dx=None, refinement=None, every=1):
    m = rovers.load_model(name)
    if s.dt is not None:
        m.opt.timestep = s.dt
    elif dt is not None:
        m.opt.timestep = dt
    dt = float(m.opt.timestep)
    d = mujoco.MjData(m)
    info = rovers.info(m)
    mujoco.mj_forward(m, d)
    root = info.root_body_id
    x0 = float(d.xpos[root][0])
    kw = {}
    if terrain is not None:
        kw["terrain"] = terrain(x0)
    if s.refinement:
        kw["refinement"] = refinement or dict(shape=(175, 175), rate=150.0)
    soil = _attach(m, d, s, preset="dry_sand", extent=extent(x0), **kw)
    ctrl = make("constant_drive", m, throttle=throttle)
    clock = _Clock()
    n = int(round(seconds / dt))
    r = info.wheel_radius
    spin_dof = [m.jnt_dofadr[j] for j in info.wheel_joint_ids]
    slips, t_goal = [], math.inf
    with clock:
        for k in range(n):
            if k % every == 0:
                d.ctrl[:] = ctrl(d.time, m, d)
            soil.step()
            if k > n // 2:
                vx = float(d.qvel[0])
                om = float(np.mean([d.qvel[j] for j in spin_dof]))
                if abs(om) > 1e-6:
                    slips.append(1.0 - vx / (r * om))
            if goal_dx is not None and t_goal == math.inf and d.xpos[root][0] - x0 >= goal_dx:
                t_goal = float(d.time)
    return m, d, soil, info, x0, float(d.xpos[root][0] - x0), float(np.mean(slips)), t_goal, \
        n * dt, clock


def _cross_profile(soil, x_band, y):
    """The rut across the track: rest surface minus the visible surface,
    averaged over x in ``x_band``, at ``y`` [m]."""
    xs = np.linspace(x_band[0], x_band[1], 11)
    X, Y = np.meshgrid(xs, y)
    z = np.asarray(soil.height(X.ravel(), Y.ravel())).reshape(X.shape)
    return (-z).mean(axis=1)          # flat terrain, rest surface z = 0


def scene_rover(s: Setting, quick=False):
    """rover4, constant throttle 0.6, 10 s (quick 3 s) on flat dry sand."""
    seconds = 3.0 if quick else 10.0
    span = 2.0 if quick else 6.5
    m, d, soil, info, x0, dist, slip, _, sim, clock = _rover_run(
        "rover4", s, seconds, 0.6, lambda x0: (x0 - 0.8, x0 + span, -0.55, 0.55))
    y = np.linspace(-0.5, 0.5, 101)
    band = (x0 + 0.3 * dist, x0 + 0.6 * dist)
    prof = _cross_profile(soil, band, y)
    # rut depth under the wheels' mid-planes, along the stretch driven
    ys = sorted({round(p[1], 3) for p in info.wheel_pos})
    xs = np.linspace(band[0], band[1], 21)
    depth = float(np.mean([-np.asarray(soil.height(xs, np.full_like(xs, yy))).mean()
                           for yy in ys]))
    car = soil.carpet
    return dict(metrics=dict(distance=dist, slip=slip, sinkage=depth),
                scales=dict(distance=None, slip=None, sinkage=None),
                profiles=dict(rut_section=(y.tolist(), prof.tolist())),
                soil=dict(soil_speed=float(np.sqrt((car.state.vel ** 2).sum(axis=0)).max()),
                          depth_left=float((car.surface() - car.model.substratum).min())),
                length=info.wheel_radius, sim_s=sim, cpu_s=clock.cpu, wall_s=clock.wall,
                substeps=soil.substeps, dt=float(m.opt.timestep),
                accuracy=soil.report.get("accuracy"))


def scene_climb(s: Setting, quick=False):
    """marsokhod, full throttle, over the env's climb step (8 s; quick 4 s)."""
    goal = CLIMB_GOAL
    seconds = 4.0 if quick else 8.0
    m, d, soil, info, x0, dist, slip, t_goal, sim, clock = _rover_run(
        "marsokhod", s, seconds, 1.0, lambda x0: (x0 - 1.0, x0 + 3.5, -0.6, 0.6),
        terrain=_terrain.climb_step, goal_dx=goal)
    car = soil.carpet
    met = dict(distance=dist)
    if math.isfinite(t_goal):
        met["time_to_goal"] = t_goal
    return dict(metrics=met, scales=dict(distance=None, time_to_goal=None),
                profiles={}, success=bool(math.isfinite(t_goal)),
                soil=dict(soil_speed=float(np.sqrt((car.state.vel ** 2).sum(axis=0)).max()),
                          depth_left=float((car.surface() - car.model.substratum).min())),
                length=info.wheel_radius, sim_s=sim, cpu_s=clock.cpu, wall_s=clock.wall,
                substeps=soil.substeps, dt=float(m.opt.timestep))


#: [m] the env's ``climb`` task's goal past the start (its step is
#: :func:`mjsoil.soil.terrain.climb_step`; tools may not import envs)
CLIMB_GOAL = 2.0


#: the paper scene's soil (bench/bench_paper_scene.py: rows under the wheels)
PAPER_EXTENT = (-1.35, 1.35, -1.30, 1.40)


def scene_paper(s: Setting, quick=False):
    """The paper's refined scene: rover4 at throttle 0.6, 3 s (quick 1.5 s)."""
    seconds = 1.5 if quick else 3.0
    m, d, soil, info, x0, dist, slip, _, sim, clock = _rover_run(
        "rover4", s, seconds, 0.6, lambda x0: PAPER_EXTENT, dt=1.0 / 600.0)
    y = np.linspace(-0.5, 0.5, 101)
    xb = (x0 + 0.2 * dist, x0 + 0.6 * dist)
    prof = _cross_profile(soil, xb, y)
    return dict(metrics=dict(rut_depth=float(prof.max()), distance=dist),
                scales=dict(rut_depth=None, distance=None),
                profiles=dict(rut_section=(y.tolist(), prof.tolist())),
                soil=dict(depth_left=float((soil.carpet.surface()
                                            - soil.carpet.model.substratum).min())),
                length=info.wheel_radius, sim_s=sim, cpu_s=clock.cpu, wall_s=clock.wall,
                substeps=soil.substeps, dt=float(m.opt.timestep))


RUNNERS = dict(wheel=scene_wheel, rover=scene_rover, climb=scene_climb, paper=scene_paper)


# ------------------------------------------------------------------ the sweep
def plan(scenes=SCENES, quick=False) -> list[tuple[str, Setting, str]]:
    """Every (scene, setting, sweep) of the report."""
    out = []
    for sc in scenes:
        cells = CELLS_QUICK if quick else CELLS
        if sc == "paper":
            cells = (0.1,) + tuple(cells)
        for c in cells:
            out.append((sc, Setting(cell=c), "cell"))
        if sc == "paper":
            for c in (0.1, 0.05, 0.02):
                if quick and c not in CELLS_QUICK + (0.1,):
                    continue
                out.append((sc, Setting(cell=c, refinement=True), "refinement"))
            continue
        if quick and sc != "wheel":
            continue
        base = dict(wheel=0.001, rover=0.002, climb=0.002)[sc]
        dts = (0.5 * base, 2 * base) if not quick else (2 * base,)
        for dt in dts:
            out.append((sc, Setting(dt=dt), "dt"))
        for k in ((2, 4) if not quick else (2,)):
            out.append((sc, Setting(sub=k), "substeps"))
        for mg in ((0, 1, 4, 16) if not quick else (0,)):
            out.append((sc, Setting(margin=mg), "margin"))
        if quick:
            continue              # float32 and refinement: compiled kernels of their own
        out.append((sc, Setting(dtype="float32"), "dtype"))
        if sc == "wheel":
            out.append((sc, Setting(refinement=True), "refinement"))
    return out


def run_one(scene: str, setting: Setting, quick: bool) -> dict:
    """One run: its metrics, or the error that stopped it."""
    row = dict(scene=scene, setting=dataclasses.asdict(setting), label=setting.label())
    try:
        row.update(RUNNERS[scene](setting, quick))
        row["ok"] = True
    except (SoilDivergenceError, ValueError) as e:
        row.update(ok=False, error=f"{type(e).__name__}: {e}"[:300])
    return row


def sweep(scenes=SCENES, quick=False, workers=1, progress=print) -> list[dict]:
    """Run :func:`plan`; serially, or on a local Ray with ``workers`` CPUs."""
    todo = plan(scenes, quick)
    rows = []
    if workers <= 1:
        for k, (sc, s, kind) in enumerate(todo):
            r = run_one(sc, s, quick)
            r["sweep"] = kind
            rows.append(r)
            if progress:
                progress(f"[{k + 1}/{len(todo)}] {sc:6s} {s.label():40s} "
                         + (f"cpu/sim {r['cpu_s'] / r['sim_s']:.3f}" if r["ok"] else r["error"]))
        return rows
    import ray
    env = {k: os.environ[k] for k in ("NUMBA_CACHE_DIR", "MUJOCO_GL", "PYTHONPATH")
           if k in os.environ}
    ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False,
             num_cpus=workers, runtime_env={"env_vars": env})
    try:
        task = ray.remote(num_cpus=1)(run_one)
        futs = [task.remote(sc, s, quick) for sc, s, _ in todo]
        for (sc, s, kind), f in zip(todo, futs):
            r = ray.get(f)
            r["sweep"] = kind
            rows.append(r)
            if progress:
                progress(f"{sc:6s} {s.label():40s} ok={r['ok']}")
    finally:
        ray.shutdown()
    return rows


# ------------------------------------------------------------------ errors
def _rel(v, ref, scale):
    sc = abs(ref) if scale is None else scale
    return abs(v - ref) / sc if sc > 0 else math.inf


def errors(rows) -> None:
    """Add ``errors`` (per metric) and ``error`` (their max) to each row,
    against its scene's reference (the finest plain cell run); the
    reference's own row gets ``reference = True``."""
    for sc in {r["scene"] for r in rows}:
        mine = [r for r in rows if r["scene"] == sc]
        plain = [r for r in mine if r["ok"] and r["sweep"] == "cell"]
        ref = min(plain, key=lambda r: r["setting"]["cell"])
        for r in mine:
            r["reference"] = r is ref
            if not r["ok"]:
                continue
            e = {}
            for k, v in ref["metrics"].items():
                if k in r["metrics"]:
                    e[k] = _rel(r["metrics"][k], v, ref["scales"].get(k))
                else:
                    e[k] = math.inf                   # e.g. the goal not reached
            for k, (x, z) in ref["profiles"].items():
                xr, zr = np.asarray(x), np.asarray(z)
                zo = np.interp(xr, r["profiles"][k][0], r["profiles"][k][1])
                depth = float(np.abs(zr).max())
                e[k] = float(np.sqrt(np.mean((zo - zr) ** 2)) / depth) if depth > 0 else math.inf
            r["errors"] = e
            r["error"] = max(e.values())
            r["cost"] = r["cpu_s"] / r["sim_s"]
            r["wall_per_sim"] = r["wall_s"] / r["sim_s"]


def cheapest(rows, scene, within) -> dict | None:
    """The cheapest (thread CPU / sim) run of ``scene`` with error <= within."""
    c = [r for r in rows if r["scene"] == scene and r["ok"] and not r["reference"]
         and r["error"] <= within]
    return min(c, key=lambda r: r["cost"]) if c else None


def accuracy_table(rows) -> dict:
    """The dimensionless table :mod:`mjsoil.cosim.accuracy` reads."""
    cell, dts, subs, margins = {}, [], [], []
    conv = []
    for sc in sorted({r["scene"] for r in rows} - set(THRESHOLD_SCENES)):
        mine = [r for r in rows if r["scene"] == sc and r["ok"]]
        plain = sorted((r for r in mine if r["sweep"] == "cell"),
                       key=lambda r: r["setting"]["cell"])
        if len(plain) < 2:
            continue
        L = plain[0]["length"]
        pts = [dict(x=r["setting"]["cell"] / L, cell=r["setting"]["cell"],
                    error=(r["error"] if not r["reference"] else 0.0), cost=r["cost"])
               for r in plain]
        # the reference's own uncertainty: the next finer run's difference
        # (the convergence shown); accuracy.py adds it to every error
        conv.append(plain[1]["error"])
        cell[sc] = pts
        default = [r for r in plain if abs(r["setting"]["cell"] - DEFAULT_CELL) < 1e-12]
        if not default:
            continue
        dref = default[0]

        def diff(r, q):
            # one setting's difference to another run of the same scene (max
            # over the metrics and profiles, the same measures as the errors)
            e = [_rel(r["metrics"][k], v, q["scales"].get(k)) if k in r["metrics"] else math.inf
                 for k, v in q["metrics"].items()]
            for k, (x, z) in q["profiles"].items():
                zq = np.asarray(z)
                zo = np.interp(np.asarray(x), r["profiles"][k][0], r["profiles"][k][1])
                depth = float(np.abs(zq).max())
                e.append(float(np.sqrt(np.mean((zo - zq) ** 2)) / depth) if depth > 0
                         else math.inf)
            return float(max(e))

        def factor(kind, key, finest):
            # each value's own effect against the factor's finest value (the
            # default 2 cm run stands for the default value)
            runs = [r for r in mine if r["sweep"] == kind]
            rows_ = [(key(dref), dref)] + [(key(r), r) for r in runs]
            fails = [key(r) for r in rows if r["scene"] == sc and not r["ok"]
                     and r["sweep"] == kind]
            if not runs:
                return []
            fin = finest(rows_)
            out = [dict(scene=sc, value=val, effect=(0.0 if r is fin[1] else diff(r, fin[1])),
                        cost=r["cost"] / dref["cost"]) for val, r in rows_]
            out += [dict(scene=sc, value=f, effect=math.inf, cost=math.nan) for f in fails]
            return out
        t0 = math.sqrt(L / G)
        dts += factor("dt", lambda r: (r["dt"] if "dt" in r else r["setting"]["dt"]) / t0,
                      lambda rr: min(rr, key=lambda t: t[0]))
        subs += factor("substeps", lambda r: r["setting"]["sub"],
                       lambda rr: max(rr, key=lambda t: t[0]))
        margins += factor("margin", lambda r: (r["setting"]["margin"] if r["setting"]["margin"]
                                               is not None else list(MARGIN_CELLS)),
                          lambda rr: max(rr, key=lambda t: max(np.atleast_1d(t[0]))))

    def worst(items, key):
        out = {}
        for it in items:
            v = it[key] if not isinstance(it[key], list) else tuple(it[key])
            v = tuple(v) if isinstance(v, list) else v
            o = out.setdefault(v, dict(value=it[key], effect=0.0, cost=0.0))
            o["effect"] = max(o["effect"], it["effect"])
            c = it.get("cost", 0.0)
            o["cost"] = max(o["cost"], c if math.isfinite(c) else 0.0)
        return list(out.values())
    # steps: an envelope over scenes is not meaningful per exact tau; keep all
    sub_rows = sorted(worst(subs, "value"), key=lambda r: r["value"])
    mrows = worst(margins, "value")
    mrows.sort(key=lambda r: r["cost"])
    return dict(
        left_out=[sc for sc in THRESHOLD_SCENES if any(r["scene"] == sc for r in rows)],
        about="mjsoil tradeoff: errors relative to each scene's converged reference; "
              "x = cell / L (L = wheel radius); step value = dt / sqrt(L / g); "
              "a factor's effect is against its finest value in the same scene (smallest "
              "step, most substeps, widest margin), all at 2 cm",
        floor=float(max(conv)) if conv else 0.0, cell=cell,
        dt=[dict(value=r["value"], effect=(r["effect"] if math.isfinite(r["effect"])
                                           else 1e9), scene=r["scene"]) for r in dts],
        substeps=sub_rows, margin=mrows, margin_default=list(MARGIN_CELLS))


# ------------------------------------------------------------------ report
def _pareto(pts):
    """Indices of the error/cost Pareto front (cheaper and more accurate)."""
    o = sorted(range(len(pts)), key=lambda i: (pts[i][0], pts[i][1]))
    front, best = [], math.inf
    for i in o:
        if pts[i][1] < best:
            front.append(i)
            best = pts[i][1]
    return front


def plots(rows, out: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    metrics = sorted({k for r in rows if r["ok"] and "errors" in r for k in r["errors"]})
    colours = dict(wheel="C0", rover="C1", climb="C2", paper="C3")
    paths = []
    for met in metrics:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for sc in SCENES:
            sel = [r for r in rows if r["scene"] == sc and r["ok"] and not r["reference"]
                   and met in r.get("errors", {}) and math.isfinite(r["errors"][met])]
            if not sel:
                continue
            pts = [(r["cost"], max(r["errors"][met], 1e-6)) for r in sel]
            for r, p in zip(sel, pts):
                ax.scatter(*p, color=colours[sc], marker="^" if r["setting"]["refinement"]
                           else "o", s=28, alpha=0.8)
                if r["sweep"] == "cell":
                    ax.annotate(f"{r['setting']['cell'] * 100:g}", p, fontsize=6,
                                xytext=(3, 2), textcoords="offset points")
            f = _pareto(pts)
            ax.plot([pts[i][0] for i in f], [pts[i][1] for i in f], color=colours[sc],
                    lw=1, label=f"{sc} (Pareto front)")
        ax.scatter([], [], color="k", marker="o", label="carpet")
        ax.scatter([], [], color="k", marker="^", label="carpet + refinement")
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_xlabel("cost: thread CPU s per simulated s")
        ax.set_ylabel(f"relative error of {met}")
        ax.set_title(f"{met}: error vs cost (labels: cell in cm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = out / f"tradeoff_{met}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def _fmt(x, f="{:.3g}"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


def markdown(rows, pngs, quick, table) -> str:
    L = []
    L.append("# Speed against error\n")
    L.append("Written by `python -m mjsoil tradeoff" + (" --quick" if quick else "") +
             "` (mjsoil/tools/tradeoff.py; scenes and definitions in its docstring). "
             "Errors are relative to each scene's converged reference (its finest cell, "
             "defaults otherwise); cost is the stepping loop's **thread CPU time per simulated "
             "second** (robust to the other processes on a shared machine), wall/sim beside "
             "it. Drawbar pull's error is per load (ΔDP/W), a profile's the RMS difference "
             "over the reference rut's depth. Markers: ○ carpet, △ carpet + refinement.\n")
    for sc in SCENES:
        mine = [r for r in rows if r["scene"] == sc]
        if not mine:
            continue
        ref = [r for r in mine if r.get("reference")]
        L.append(f"\n## {sc}\n")
        if ref:
            r0 = ref[0]
            L.append("Reference (" + r0["label"] + "): " + ", ".join(
                f"{k} = {_fmt(v, '{:.4g}')}" for k, v in r0["metrics"].items())
                + "; soil: " + ", ".join(f"{k} = {_fmt(v, '{:.3g}')}"
                                         for k, v in r0.get("soil", {}).items())
                + f"; L = {r0['length']:.3g} m, substeps {r0['substeps']}.\n")
        mets = list(ref[0]["errors"]) if ref and "errors" in ref[0] else []
        L.append("| sweep | setting | " + " | ".join(f"err {m}" for m in mets)
                 + " | max err | CPU/sim | wall/sim |")
        L.append("|" + "---|" * (len(mets) + 5))
        for r in mine:
            if not r["ok"]:
                L.append(f"| {r['sweep']} | {r['label']} | " + " | ".join("—" for _ in mets)
                         + f" | failed: {r['error'][:90]} | — | — |")
                continue
            tag = " (reference)" if r["reference"] else ""
            L.append(f"| {r['sweep']} | {r['label']}{tag} | "
                     + " | ".join(_fmt(r["errors"].get(m)) for m in mets)
                     + f" | {_fmt(r['error'])} | {r['cost']:.3g} | {r['wall_per_sim']:.3g} |")
        L.append("\nCheapest setting within:\n")
        L.append("| within | setting | max err | CPU/sim |")
        L.append("|---|---|---|---|")
        for w in (0.01, 0.02, 0.05, 0.10):
            c = cheapest(rows, sc, w)
            L.append(f"| {w * 100:g} % | " + (f"{c['label']} | {c['error']:.3g} | "
                                               f"{c['cost']:.3g} |" if c else
                                               "none measured (only the reference) | — | — |"))
    L.append("\n## Convergence of the references\n")
    for sc, pts in table["cell"].items():
        L.append(f"- {sc}: the next-finest cell ({pts[1]['cell'] * 100:g} cm) differs from the "
                 f"reference ({pts[0]['cell'] * 100:g} cm) by {pts[1]['error']:.3g} (max over "
                 f"metrics).")
    for sc in table.get("left_out", []):
        pts = sorted((r for r in rows if r["scene"] == sc and r["ok"] and r["sweep"] == "cell"),
                     key=lambda r: r["setting"]["cell"])
        if len(pts) > 1:
            L.append(f"- {sc}: **not converged** — the next-finest cell "
                     f"({pts[1]['setting']['cell'] * 100:g} cm) differs from the finest by "
                     f"{pts[1]['error']:.3g}; its outcome is a threshold (over the step or "
                     f"stalled), so it is reported here but left out of the accuracy table.")
    L.append(f"\nThe accuracy table's floor (the references' uncertainty, scenes of the "
             f"table): {table['floor']:.3g}; `attach(accuracy=)` refuses to promise less.\n")
    L.append("\n## What `attach(accuracy=)` picks from this table\n")
    L.append("Cell, margin, substeps (a multiple of the stability bound's) and the expected "
             "error (the sum of the cell's envelope error over the table's scenes and the "
             "measured effects of step, substeps and margin), for the bundled rovers at their "
             "MJCF step (2 ms):\n")
    L.append("| model | accuracy | cell | margin | substeps x | expected error |")
    L.append("|---|---|---|---|---|---|")
    from ..cosim._model import custom, select_geoms
    for name in ("rover4", "marsokhod"):
        m = rovers.load_model(name)
        ids = select_geoms(m, custom(m, "mjsoil/geoms"), None)
        for a in (0.1, 0.2, 0.5):
            try:
                c = _acc.choose(a, m, ids, table=table)
                L.append(f"| {name} | {a:g} | {c['cell'] * 100:.3g} cm | {c['margin_cells']} | "
                         f"{c['substeps_factor']} | {_fmt(c['expected_error'])} |")
            except ValueError as e:
                L.append(f"| {name} | {a:g} | refused: {str(e)[:120]} | | | |")
    L.append("\n## Pareto plots\n")
    for p in pngs:
        L.append(f"![{p.stem}]({p.name})")
    L.append("\n## Machine-readable\n")
    L.append(f"Every run: `tradeoff_runs.json` here; the dimensionless table read by "
             f"`attach(accuracy=)`: `mjsoil/cosim/{_acc.TABLE_PATH.name}`.\n")
    return "\n".join(L) + "\n"


def _jsonable(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    return o


def main(out="docs", scenes=SCENES, quick=False, workers=1, table_path=None,
         progress=print, rerender=False) -> list[pathlib.Path]:
    """Sweep, report, write; returns the paths written. ``table_path``: where
    the accuracy table goes (default: beside :mod:`mjsoil.cosim.accuracy`,
    but a ``--quick`` run writes it into ``out`` instead, so that a quick
    run never replaces the measured table)."""
    bad = [s for s in scenes if s not in SCENES]
    if bad:
        raise ValueError(f"scenes = {bad} are invalid: valid {', '.join(SCENES)}")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = out / "tradeoff_runs.json"
    if rerender:
        # the report again from the runs measured before (no new runs)
        rows = [r for r in json.loads(runs.read_text()) if r["scene"] in scenes]
        for r in rows:
            if r.get("ok"):
                r["profiles"] = {k: tuple(v) for k, v in r["profiles"].items()}
    else:
        rows = sweep(scenes, quick, workers, progress)
    errors(rows)
    table = accuracy_table(rows)
    pngs = plots(rows, out)
    md = out / "speed_vs_error.md"
    md.write_text(markdown(rows, pngs, quick, table))
    runs.write_text(json.dumps(_jsonable(rows), indent=1))
    if table_path is None:
        table_path = out / _acc.TABLE_PATH.name if quick else _acc.TABLE_PATH
    table_path = pathlib.Path(table_path)
    table_path.write_text(json.dumps(_jsonable(table), indent=1))
    return [md, runs, table_path, *pngs]
