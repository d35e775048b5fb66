"""``mjsoil bank``: the marsokhod climbs a sand bank whose edge crumbles
(issue #13 item 5), in one of three soils of the same scene:

``hybrid``  the carpet (dry sand) everywhere, the bank's edge an
            agglomerate patch (``attach(..., grains=box)``): a box
            BANK_PATCH around the edge, its top the bank's top, DEPTH m deep,
            filled with ``agglomerate_2b`` grains of GRAIN_RADIUS; in front
            of the bank the patch is the bank's whole face (a cohesive cliff
            of grains standing on the ground);
``carpet``  the same bank all carpet (it cannot break);
``grains``  grains wherever the rover drives: a patch covering the whole
            drive area whose top follows the terrain (a skin ALL_DEPTH m
            deep of coarser grains, ALL_RADIUS, over the carpet as its
            floor), the bank's edge included.

The bank: ``terrain.step`` of BANK_RISE m at BANK_X m ahead of the rover's
start, a C1 ramp BANK_WIDTH m wide (the ``climb`` task's step, nearer).
The rover drives at full throttle (``constant_drive``) for ``seconds``.

Written into ``out``: ``metrics.json`` (did it climb, when, slip, grains
broken off the edge, cost: wall and thread CPU per simulated second of the
steps after the first, which compiles or loads the kernels),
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
ALL_DEPTH, ALL_RADIUS = 0.06, 0.015
#: the soil bin [m] (x from behind the start to past the bank, y across)
EXTENT = (-0.9, 2.1, -0.8, 0.8)
CELL = 0.02
VARIANTS = ("hybrid", "carpet", "grains")
GRAIN_RGBA = (0.80, 0.62, 0.38, 1.0)


def bank_terrain() -> _terrain.Terrain:
    return _terrain.step(x0=BANK_X, rise=BANK_RISE, width=BANK_WIDTH, depth=0.3)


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
        soil = attach(model, data, grains=box, depth=ALL_DEPTH, grain_radius=ALL_RADIUS,
                      grain_preset=GRAIN_PRESET, grain_top="terrain", **kw)
    return model, data, soil, _rovers.info(model)


def _carpet_of(soil):
    return soil.carpet if hasattr(soil, "grains") else soil


def draw_grains(scene, ag, rgba=GRAIN_RGBA) -> int:
    """Add the grains of ``ag`` to the MjvScene ``scene`` as spheres (as
    many as it has room for); returns how many were drawn."""
    n = min(ag.n, scene.maxgeom - scene.ngeom)
    eye = np.eye(3).ravel()
    rgba = np.asarray(rgba, np.float32)
    for i in range(n):
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([ag.rad[i], 0, 0]),
                            ag.pos[i], eye, rgba)
        scene.ngeom += 1
    return n


def _frame(frames, data, soil):
    render.update_hfield(frames.model, _carpet_of(soil), frames.renderer)
    cam = frames.camera
    if isinstance(cam, mujoco.MjvCamera):
        cam.lookat[:] = data.xpos[frames.body]
    frames.renderer.update_scene(data, camera=cam)
    if hasattr(soil, "grains"):
        draw_grains(frames.renderer.scene, soil.soil)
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
    rec_t, rec_x, slips = [], [], []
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
        below = ag.pos[:, 2] < BANK_RISE - (DEPTH if variant == "hybrid" else ALL_DEPTH)
        edge = (p0[:, 0] > BANK_X - 0.10) & (p0[:, 0] < BANK_X + 0.25)
        metrics.update(
            grains=int(ag.n),
            grains_moved_over_one_diameter=int((moved > d).sum()),
            fraction_moved_over_one_diameter=float((moved > d).mean()),
            edge_grains=int(edge.sum()),
            edge_grains_moved_over_one_diameter=int((moved[edge] > d).sum()),
            edge_grains_fallen=int((edge & (p0[:, 2] > BANK_RISE - 0.03)
                                    & (ag.pos[:, 2] < p0[:, 2] - d)).sum()),
            grain_substeps=int(soil.substeps))
        del below
    car = _carpet_of(soil).carpet
    sink = -car.state.u[2, -1]
    metrics["carpet_sinkage_max_m"] = float(sink.max())
    (out / "metrics.json").write_text(json.dumps(_json_safe(metrics), indent=2) + "\n")
    return _json_safe(metrics)
