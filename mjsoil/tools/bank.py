"""``mjsoil bank``: the marsokhod climbs a sand bank whose edge crumbles
(issue #13 item 5), in one of three soils of the same scene:

``hybrid``  the carpet (dry sand) everywhere, the bank's edge an
            agglomerate patch (``attach(..., grains=box)``): a box
            BANK_PATCH around the edge, its top the bank's top, DEPTH m deep,
            filled with ``agglomerate_2b`` grains of GRAIN_RADIUS; in front
            of the bank the patch is the bank's whole face (a cohesive cliff
            of grains standing on the ground);
``carpet``  the same bank all carpet (it cannot break);
``grains``  all grain where the rover drives: a patch covering the whole
            drive area, the bank with it, its top the terrain's surface, as
            deep as the rover's load reaches (:func:`feel_depth`: where the
            wheels' added vertical stress has decayed to FEEL_RATIO of the
            overburden, 0.26 m), of coarser grains (ALL_RADIUS, one size:
            the grains' neighbour list has one cutoff, so a mix of sizes
            costs more per fine grain than the coarse ones save), on the
            carpet as its deformable substratum.

The bank: ``terrain.step`` of BANK_RISE m at BANK_X m ahead of the rover's
start, a C1 ramp BANK_WIDTH m wide (the ``climb`` task's step, nearer).
The rover drives at full throttle (``constant_drive``) for ``seconds``.

Written into ``out``: ``metrics.json`` (did it climb, when, distance, slip,
the rover's pitch, the volume broken off the edge, cost: wall and thread CPU
per simulated second of the steps after the first, which compiles or loads
the kernels),
``bank.mp4`` (grains drawn as spheres added to the scene) and ``bank.png``
(a still frame at the end).
"""
from __future__ import annotations

import json
import math
import pathlib
import time

import mujoco
import numpy as np

from .. import attach
from ..soil import terrain as _terrain
from ..vehicles import controllers as _controllers
from ..vehicles import rovers as _rovers
from . import render
from .rollout import _json_safe, _open_writer, place_on_terrain

BANK_X, BANK_RISE, BANK_WIDTH = 0.7, 0.12, 0.10
#: the patch around the bank's edge [m]: x from the ramp's foot - 5 cm to
#: 20 cm over its top, y across both wheel tracks
BANK_PATCH = (BANK_X - 0.10, BANK_X + 0.25, -0.45, 0.45)
DEPTH, GRAIN_RADIUS, GRAIN_PRESET = 0.06, 0.01, "agglomerate_2b"
ALL_RADIUS = 0.02
#: the all-grain bed reaches down to where the rover's added vertical stress
#: is this fraction of the overburden (the usual "influence depth" of a
#: footing: below it the soil carries mostly its own weight, and the carpet
#: under the grains stands for it)
FEEL_RATIO = 0.2
#: [m] wheel sinkage that sets the footprint's length for feel_depth: the
#: all-carpet run's (max 0.042 m, docs/agglomerates.md)
FEEL_SINKAGE = 0.04
#: the edge zone [m] whose collapse is counted: from the ramp's foot to 15 cm
#: over its top (x), across the patch (y)
EDGE = (BANK_X - BANK_WIDTH / 2, BANK_X + 0.15 + BANK_WIDTH / 2, -0.45, 0.45)
#: the soil bin [m] (x from behind the start to past the bank, y across)
EXTENT = (-0.9, 2.1, -0.8, 0.8)
CELL = 0.02
VARIANTS = ("hybrid", "carpet", "grains")
GRAIN_RGBA = (0.80, 0.62, 0.38, 1.0)


def bank_terrain() -> _terrain.Terrain:
    return _terrain.step(x0=BANK_X, rise=BANK_RISE, width=BANK_WIDTH, depth=0.3)


def footing_stress(z, centres, pressure, length, width, at, n=20) -> np.ndarray:
    """[Pa] vertical stress at depth ``z`` [m] under the points ``at`` (k, 2)
    [m] of an elastic half-space loaded by uniform ``pressure`` [Pa] on
    rectangles ``length`` (along x) x ``width`` (along y) [m] centred on
    ``centres`` (w, 2) [m]: Boussinesq's point load ``3 P z^3 / (2 pi R^5)``
    integrated by the midpoint rule on ``n`` x ``n`` cells per rectangle."""
    u = (np.arange(n) + 0.5) / n - 0.5
    ex, ey = np.meshgrid(u * length, u * width)
    c = np.asarray(centres, float)
    px = (c[:, 0, None] + ex.ravel()).ravel()
    py = (c[:, 1, None] + ey.ravel()).ravel()
    a = np.asarray(at, float).reshape(-1, 2)
    dP = pressure * length * width / ex.size
    R2 = (px[None] - a[:, :1]) ** 2 + (py[None] - a[:, 1:]) ** 2 + z * z
    return np.sum(3.0 * dP * z ** 3 / (2.0 * math.pi * R2 ** 2.5), axis=1)


def feel_depth(info=None, *, sinkage=FEEL_SINKAGE, ratio=FEEL_RATIO, bulk_density=1590.0,
               g=9.81, step=0.005) -> float:
    """[m] how deep the rover's load reaches: the depth under a wheel's
    centre where the vertical stress its wheels add (:func:`footing_stress`
    over every wheel's footprint, ``wheel_width`` x the rolling contact
    length ``sqrt(2 r sinkage)``, each wheel carrying an equal share of the
    weight; under the wheel where it is largest) falls to ``ratio`` of the
    overburden ``bulk_density g z`` (``bulk_density`` [kg/m^3]: the grain
    bed's, 0.6 x 2650), rounded up to ``step`` [m]. ``info`` the rover
    (:func:`mjsoil.vehicles.rovers.info`; default the marsokhod)."""
    if info is None:
        m = mujoco.MjModel.from_xml_string(_rovers.load_xml("marsokhod"))
        info = _rovers.info(m)
    r, b = info.wheel_radius, info.wheel_width
    length = math.sqrt(2.0 * r * sinkage)
    w = np.array(info.wheel_pos)[:, :2]
    q = info.total_mass * g / len(w) / (b * length)        # contact pressure [Pa]
    k = 1
    while k * step < 10.0:
        z = k * step
        if footing_stress(z, w, q, length, b, w).max() <= ratio * bulk_density * g * z:
            return round(z, 6)
        k += 1
    raise ValueError(f"the rover's stress does not decay to {ratio} of the overburden")


def build(variant: str, *, width=640, height=480, video=True):
    """(model, data, soil, info): the marsokhod on the bank, ``variant`` soil."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown bank variant {variant!r}; valid: {', '.join(VARIANTS)}")
    terr = bank_terrain()
    xml = _rovers.load_xml("marsokhod")
    m0 = mujoco.MjModel.from_xml_string(xml)
    d0 = mujoco.MjData(m0)
    place_on_terrain(m0, d0, terr)
    probe = attach(m0, d0, preset="dry_sand", terrain=terr, extent=EXTENT, cell=CELL)
    layout = render.layout_for(probe.carpet.model)
    del probe, m0, d0
    model = mujoco.MjModel.from_xml_string(render.scene_xml(xml, layout, width=width,
                                                            height=height))
    data = mujoco.MjData(model)
    place_on_terrain(model, data, terr)
    kw = dict(preset="dry_sand", terrain=terr, extent=EXTENT, cell=CELL)
    if variant == "carpet":
        soil = attach(model, data, **kw)
    elif variant == "hybrid":
        soil = attach(model, data, grains=BANK_PATCH, depth=DEPTH, grain_radius=GRAIN_RADIUS,
                      grain_preset=GRAIN_PRESET, **kw)
    else:
        x = float(data.xpos[_rovers.info(model).root_body_id][0])
        box = (x - 0.55, EXTENT[1] - 0.3, -0.45, 0.45)
        soil = attach(model, data, grains=box, depth=feel_depth(_rovers.info(model)),
                      grain_radius=ALL_RADIUS, grain_preset=GRAIN_PRESET, grain_top="terrain",
                      **kw)
    return model, data, soil, _rovers.info(model)


def _carpet_of(soil):
    return soil.carpet if hasattr(soil, "grains") else soil


def draw_grains(scene, ag, rgba=GRAIN_RGBA, surface=None) -> int:
    """Add the grains of ``ag`` to the MjvScene ``scene`` as spheres (as
    many as it has room for: with ``surface(x, y)`` [m] given, the highest
    over it first, the buried ones last); returns how many were drawn."""
    n = min(ag.n, scene.maxgeom - scene.ngeom)
    eye = np.eye(3).ravel()
    rgba = np.asarray(rgba, np.float32)
    order = np.arange(ag.n) if surface is None or n == ag.n else \
        np.argsort(surface(ag.pos[:, 0], ag.pos[:, 1]) - ag.pos[:, 2], kind="stable")
    for i in order[:n]:
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([ag.rad[i], 0, 0]),
                            ag.pos[i], eye, rgba)
        scene.ngeom += 1
    return n


def ground_height(soil, x, y) -> np.ndarray:
    """Top of the ground [m] at the points ``x``, ``y`` [m]: the carpet's
    surface, or the grains' tops over it (each grain's top ``z + r``, the
    highest per 1 cm bin), whichever is higher."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    h = np.asarray(_carpet_of(soil).height(x, y), float)
    if not hasattr(soil, "grains"):
        return h
    ag = soil.soil
    b = 0.01
    ix = np.floor(ag.pos[:, 0] / b).astype(np.int64)
    iy = np.floor(ag.pos[:, 1] / b).astype(np.int64)
    i0, j0 = ix.min(), iy.min()
    top = np.full((iy.max() - j0 + 1, ix.max() - i0 + 1), -np.inf)
    np.maximum.at(top, (iy - j0, ix - i0), ag.pos[:, 2] + ag.rad)
    qi = np.floor(x / b).astype(np.int64) - i0
    qj = np.floor(y / b).astype(np.int64) - j0
    ok = (qi >= 0) & (qj >= 0) & (qi < top.shape[1]) & (qj < top.shape[0])
    hg = np.full(x.shape, -np.inf)
    hg[ok] = top[qj[ok], qi[ok]]
    return np.maximum(h, hg)


def _edge_grid():
    g = 0.01
    xs = np.arange(EDGE[0] + g / 2, EDGE[1], g)
    ys = np.arange(EDGE[2] + g / 2, EDGE[3], g)
    X, Y = np.meshgrid(xs, ys)
    return X.ravel(), Y.ravel(), g * g


def pitch_deg(data, body) -> float:
    """The body's pitch [deg], nose (its x axis) up positive."""
    return math.degrees(math.asin(float(np.clip(data.xmat[body][6], -1.0, 1.0))))


def _frame(frames, data, soil):
    render.update_hfield(frames.model, _carpet_of(soil), frames.renderer)
    cam = frames.camera
    if isinstance(cam, mujoco.MjvCamera):
        cam.lookat[:] = data.xpos[frames.body]
    frames.renderer.update_scene(data, camera=cam)
    if hasattr(soil, "grains"):
        draw_grains(frames.renderer.scene, soil.soil, surface=bank_terrain().surface)
    return frames.renderer.render()


def run_bank(variant="hybrid", seconds=6.0, out="out_bank", video=True, fps=30, width=640,
             height=480) -> dict:
    """Drive the marsokhod up the bank on the ``variant`` soil for
    ``seconds`` [s]; metrics, video and still into ``out``. Returns the
    metrics."""
    seconds = float(seconds)
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"seconds = {seconds!r} is invalid: must be > 0")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    model, data, soil, info = build(variant, width=width, height=height, video=video)
    t_build = time.perf_counter() - t0
    ctl = _controllers.make("constant_drive", model)
    dt = float(model.opt.timestep)
    n_steps = max(1, int(round(seconds / dt)))
    root = info.root_body_id
    wb = np.array(info.wheel_body_ids)
    wj = np.array([model.jnt_dofadr[j] for j in info.wheel_joint_ids])
    frames = render.FrameRenderer(model, width, height, camera="track", body=root) \
        if video else None
    writer = _open_writer(out / "bank.mp4", fps) if video else None
    ag = soil.soil if variant != "carpet" else None
    p0 = ag.pos.copy() if ag is not None else None
    top_wheel = BANK_RISE + info.wheel_radius - 0.03     # a wheel centre over the bank's top
    climbed_at = None
    rec_t, rec_x, slips, pitches = [], [], [], []
    ex, ey, ea = _edge_grid()
    mujoco.mj_forward(model, data)
    h_edge0 = ground_height(soil, ex, ey)
    wall = cpu = 0.0
    frame_every = max(1, int(round(1.0 / (fps * dt))))
    rec_every = max(1, int(round(0.02 / dt)))
    n_frames = 0
    first = 0.0
    error = None
    mujoco.mj_forward(model, data)
    try:
        for k in range(n_steps):
            if frames is not None and k % frame_every == 0:
                writer.append_data(_frame(frames, data, soil))
                n_frames += 1
            data.ctrl[:] = ctl(data.time, model, data)
            w0, c0 = time.perf_counter(), time.thread_time()
            soil.step(1)
            if k == 0:      # the first step compiles or loads the kernels: apart
                first = time.perf_counter() - w0
            else:
                wall += time.perf_counter() - w0
                cpu += time.thread_time() - c0
            if k % rec_every == 0:
                rec_t.append(data.time)
                rec_x.append(float(data.xpos[root][0]))
                pitches.append(pitch_deg(data, root))
                v = data.cvel[wb, 3]            # forward speed of each wheel centre
                om = data.qvel[wj]
                rim = np.abs(om) * info.wheel_radius
                ok = rim > 1e-3
                if ok.any():
                    slips.append(float(np.mean(1.0 - v[ok] / rim[ok])))
                if climbed_at is None and (data.xpos[wb][:, 2] > top_wheel).all():
                    climbed_at = float(data.time)
    except Exception as e:          # a diverged run still reports what it did
        error = f"{type(e).__name__}: {e}"
    finally:
        if frames is not None:
            img = _frame(frames, data, soil)
            import imageio.v2 as iio
            iio.imwrite(out / "bank.png", img)
            frames.close()
        if writer is not None:
            writer.close()
    sim = float(data.time)
    metrics = dict(
        variant=variant, rover=info.name, seconds=seconds, sim_s=sim, timestep_s=dt,
        error=error, bank=dict(x=BANK_X, rise=BANK_RISE, width=BANK_WIDTH),
        climbed=climbed_at is not None, climb_time_s=climbed_at,
        x_start=rec_x[0] if rec_x else None, x_end=float(data.xpos[root][0]),
        distance_m=float(data.xpos[root][0]) - rec_x[0] if rec_x else None,
        pitch_max_deg=max(pitches) if pitches else None,
        pitch_end_deg=pitch_deg(data, root),
        edge_zone=list(EDGE),
        edge_surface_lowered_m3=float(np.maximum(h_edge0 - ground_height(soil, ex, ey),
                                                 0.0).sum() * ea),
        wheel_z_end=[float(z) for z in data.xpos[wb][:, 2]],
        slip_mean=float(np.mean(slips)) if slips else None,
        wall_physics_s=wall, cpu_physics_s=cpu, wall_build_s=t_build, wall_first_step_s=first,
        wall_over_sim=wall / (sim - dt) if sim > dt else None,
        cpu_over_sim=cpu / (sim - dt) if sim > dt else None,
        soil_report=getattr(soil, "report", {}),
        video=dict(file="bank.mp4", frames=n_frames, fps=fps) if video else None,
    )
    if ag is not None:
        moved = np.linalg.norm(ag.pos - p0, axis=1)
        d = 2.0 * float(ag.rad.max())
        edge = (p0[:, 0] > BANK_X - 0.10) & (p0[:, 0] < BANK_X + 0.25)
        # the edge's collapse: grains of the edge zone above the ground's
        # level that fell more than a diameter, as a bulk volume (their own
        # volume over the patch's solid fraction as laid)
        zone = ((p0[:, 0] > EDGE[0]) & (p0[:, 0] < EDGE[1]) & (p0[:, 1] > EDGE[2])
                & (p0[:, 1] < EDGE[3]) & (p0[:, 2] > 0.0))
        fell = zone & (ag.pos[:, 2] < p0[:, 2] - d)
        vol = 4.0 / 3.0 * math.pi * ag.rad ** 3
        phi = float(soil.report.get("solid_fraction", float("nan")))
        metrics.update(
            edge_grains_collapsed=int(fell.sum()),
            edge_collapse_volume_m3=float(vol[fell].sum() / phi),
            solid_fraction=phi,
            grains=int(ag.n),
            grains_moved_over_one_diameter=int((moved > d).sum()),
            fraction_moved_over_one_diameter=float((moved > d).mean()),
            edge_grains=int(edge.sum()),
            edge_grains_moved_over_one_diameter=int((moved[edge] > d).sum()),
            edge_grains_fallen=int((edge & (p0[:, 2] > BANK_RISE - 0.03)
                                    & (ag.pos[:, 2] < p0[:, 2] - d)).sum()),
            grain_substeps=int(soil.substeps))
    car = _carpet_of(soil).carpet
    sink = -car.state.u[2, -1]
    metrics["carpet_sinkage_max_m"] = float(sink.max())
    (out / "metrics.json").write_text(json.dumps(_json_safe(metrics), indent=2) + "\n")
    return _json_safe(metrics)


def table(rows) -> str:
    """The variants' metrics (``run_bank``'s, in one process for the cost
    ratios to compare) side by side, as a Markdown table."""
    rows = list(rows)
    base = next((r for r in rows if r["variant"] == "carpet"), None)

    def f(x, fmt):
        return "–" if x is None else format(x, fmt)

    def litres(x):
        return "–" if x is None else f"{1e3 * x:.2f}"

    lines = [
        ("", [r["variant"] for r in rows]),
        ("grains (radius [cm])", [f"{r['grains']} ({100 * r['soil_report']['grain_radius']:g})"
                                 if r.get("grains") else "0" for r in rows]),
        ("grain depth under the top [m]", [f(r["soil_report"].get("patch", {}).get("depth"),
                                             ".3g") for r in rows]),
        ("climbed (all wheel centres over the top) at [s]",
         [f(r["climb_time_s"], ".2f") if r["climbed"] else "no" for r in rows]),
        ("distance [m]", [f(r["distance_m"], ".3f") for r in rows]),
        ("pitch max / end [deg]", [f"{r['pitch_max_deg']:.1f} / {r['pitch_end_deg']:.1f}"
                                   for r in rows]),
        ("mean slip", [f(r["slip_mean"], ".2f") for r in rows]),
        ("edge collapse, grains fallen > 1 d [L bulk]",
         [litres(r.get("edge_collapse_volume_m3")) for r in rows]),
        ("edge zone's surface lowered (ruts + collapse) [L]",
         [litres(r["edge_surface_lowered_m3"]) for r in rows]),
        ("carpet max sinkage [m]", [f(r["carpet_sinkage_max_m"], ".3f") for r in rows]),
        ("thread CPU / simulated s", [f(r["cpu_over_sim"], ".2f") for r in rows]),
        ("CPU x all-carpet", [f(r["cpu_over_sim"] / base["cpu_over_sim"], ".1f")
                              if base and base["cpu_over_sim"] and r["cpu_over_sim"] else "–"
                              for r in rows]),
        ("wall / simulated s", [f(r["wall_over_sim"], ".2f") for r in rows]),
        ("build + settle wall [s]", [f(r["wall_build_s"], ".1f") for r in rows]),
        ("error", [r["error"] or "–" for r in rows]),
    ]
    out = [f"| {lines[0][0]} | " + " | ".join(lines[0][1]) + " |",
           "|---|" + "---|" * len(rows)]
    out += [f"| {k} | " + " | ".join(str(c) for c in v) + " |" for k, v in lines[1:]]
    return "\n".join(out) + "\n"
