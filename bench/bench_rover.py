"""Rover and single-wheel cost on the soil, beside the rigid plane and Chrono SCM
(not a test: a timing is a benchmark, DESIGN §7).

1. rover4 driving straight (ConstantDrive) for 10 s on a 6 m x 3 m soil at
   2 cm cells, and the same rover, controller and step on MuJoCo's rigid
   plane (``rovers.load_model(..., floor=True)``), in one run: wall-time
   ratio soil/rigid, real-time factor (wall / simulated time, < 1 is faster
   than real time) and the share of the time spent in MuJoCo, in the
   contacts and in the carpet.
2. A single rigid wheel (radius 0.5 m, width 0.4 m, 4900 N load, 2 ms step)
   driven at 1 rad/s on a slide-x / slide-z rig, on 2 cm and 5 cm cells:
   wall / simulated time.

Both are printed beside Project Chrono SCM's published figures for this
machine class (single wheel 1.00 at 2 cm and 0.136 at 5 cm; HMMWV 7.1 and
1.40) and the project's targets (ratio <= 2, rover RTF <= 0.05, wheel <=
0.05 at 2 cm).

The coupler runs contacts and carpet in one compiled call, so
``soil.timers`` has one "soil" phase. To split it, the rover is run a
second time with the same compiled pieces called one by one
(:func:`_split_step`, a mirror of ``coupler._coupled_step``); the mirror is
checked against the real step (same trajectory to round-off) before its
split is used, and its contact/carpet proportion apportions the real run's
soil time.

Each case is run ``--repeat`` times (default 3) and the fastest is kept.

    python bench/bench_rover.py [--quick] [--repeat 3] [--preset dry_sand] [--throttle 0.6]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil import controllers, rovers  # noqa: E402
from mjsoil import coupler as C  # noqa: E402
from mjsoil.carpet import carpet_region  # noqa: E402
from mjsoil.coupler import attach  # noqa: E402

#: Project Chrono SCM, published real-time factors (wall / simulated time)
CHRONO = {"wheel_2cm": 1.00, "wheel_5cm": 0.136, "hmmwv_2cm": 7.1, "hmmwv_5cm": 1.40}
TARGET = {"ratio": 2.0, "rover_rtf": 0.05, "wheel_rtf_2cm": 0.05}


# --------------------------------------------------------------------------- rover
def _rover_scene(soil_on: bool, preset: str, cell: float, length: float, width: float):
    m = rovers.load_model("rover4", floor=not soil_on)
    d = mujoco.MjData(m)
    soil = None
    if soil_on:
        # the rover starts 0.8 m from the soil's rear edge, centred across it
        soil = attach(m, d, preset=preset, cell=cell,
                      extent=(-0.8, length - 0.8, -width / 2, width / 2))
    return m, d, soil


def _drive(m, d, soil, ctl, seconds, step=None):
    """Controller + physics for ``seconds``; returns the wall time [s]."""
    n = int(round(seconds / m.opt.timestep))
    if step is None:
        step = soil.step if soil is not None else (lambda: mujoco.mj_step(m, d))
    t0 = time.perf_counter()
    for _ in range(n):
        d.ctrl[:] = ctl(d.time, m, d)
        step()
    return time.perf_counter() - t0


def _split_step(soil, tm):
    """One physics step of ``soil`` with the coupler's compiled pieces called
    separately, timing MuJoCo, the contacts (geom state, active domains,
    contact laws and reactions) and the carpet into ``tm``."""
    m, d, c = soil.model, soil.data, soil.carpet
    cm = c.model
    ct = c.contact
    ux, uy, uz = c.state.u[0, -1], c.state.u[1, -1], c.state.u[2, -1]
    vx, vy, vz = c.state.vel[0, -1], c.state.vel[1, -1], c.state.vel[2, -1]
    t0 = time.perf_counter()
    mujoco.mj_step1(m, d)
    t1 = time.perf_counter()
    soil._old[:soil.nrect] = soil.rects[:soil.nrect]
    nold = soil.nrect
    C._geom_state(soil.geom_ids, soil.geom_body, m.body_rootid, d.geom_xpos, d.geom_xmat,
                  d.cvel, d.subtree_com, soil._gpos0, soil.gmat, soil.gvel, soil.gomg)
    dy = cm.y[1] - cm.y[0] if cm.ny > 1 else 1e30
    nrect = C._domains(soil.gtype, soil.gsize, soil._gpos0, soil.gmat, soil.gvel,
                       m.opt.timestep, cm.x[0], cm.y[0], cm.x[1] - cm.x[0], dy, cm.nx, cm.ny,
                       soil.margin, soil.zmax_soil, soil.grect, soil.rects)
    soil.nrect = nrect
    C._clear_stale(soil._old, nold, soil.rects, nrect, ct["k"], soil.cgeom, soil.st, soil.ft,
                   c.f_ext, soil.bias)
    soil.wrench_body[:] = 0.0
    soil.wrench_geom[:] = 0.0
    soil.soil_force[:] = 0.0
    c.world_force[:] = 0.0
    h = m.opt.timestep / soil.substeps
    t_contact = time.perf_counter() - t1
    t_carpet = 0.0
    for k in range(soil.substeps):
        ta = time.perf_counter()
        soil.gpos[:] = soil._gpos0 + soil.gvel * (k * h)
        C._contact_prepare(soil.rects, nrect, soil.grect, soil.gtype, soil.gsize, soil.gpos,
                           soil.gmat, soil.gvel, soil.gomg, cm.x, cm.y, soil.rest_top, ux, uy, uz,
                           vx, vy, vz, cm.cell_area, soil.kn, soil.cn_visc, soil.kt, soil.ct_visc,
                           soil.mu, h, soil.dbest, ct["k"], ct["c"], ct["n"], ct["pen"], ct["vn"],
                           soil.cgeom, soil.st, soil.ft, ct["f"], c.f_ext, soil.bias)
        tb = time.perf_counter()
        for r in range(nrect):
            j0, j1, i0, i1 = soil.rects[r]
            if carpet_region(h, soil._cs, j0, j1, i0, i1, c.world_force) >= 0:
                raise RuntimeError("soil diverged in the split run")
        tc = time.perf_counter()
        C._contact_reaction(soil.rects, nrect, soil.geom_body, d.xipos, cm.x, cm.y,
                            soil.rest_top, ux, uy, uz, soil.cgeom, ct["n"], ct["f"], soil.ft,
                            soil.wrench_body, soil.wrench_geom, soil.soil_force)
        td = time.perf_counter()
        t_contact += (tb - ta) + (td - tc)
        t_carpet += tc - tb
    ta = time.perf_counter()
    inv = 1.0 / soil.substeps
    soil.wrench_body *= inv
    soil.wrench_geom *= inv
    soil.soil_force *= inv
    c.world_force *= inv
    c.state.time += m.opt.timestep
    d.xfrc_applied[soil._soil_bodies] = soil.wrench_body[soil._soil_bodies]
    t2 = time.perf_counter()
    t_contact += t2 - ta
    mujoco.mj_step2(m, d)
    t3 = time.perf_counter()
    tm["mujoco"] += (t1 - t0) + (t3 - t2)
    tm["contact"] += t_contact
    tm["carpet"] += t_carpet


def bench_rover(preset, cell, seconds, throttle, length=6.0, width=3.0, repeat=3):
    ctl = controllers.ConstantDrive(throttle)
    # warm-up: compile (or load) every kernel, outside the timings
    m, d, soil = _rover_scene(True, preset, cell, length, width)
    _drive(m, d, soil, ctl, 0.05)
    tm = dict(mujoco=0.0, contact=0.0, carpet=0.0)
    _drive(m, d, soil, ctl, 0.02, step=lambda: _split_step(soil, tm))
    ctl.reset()

    # best of `repeat` (the machine is shared: the minimum is the least disturbed)
    wall_soil = wall_rigid = np.inf
    for _ in range(repeat):
        ctl.reset()
        m, d, soil = _rover_scene(True, preset, cell, length, width)
        w = _drive(m, d, soil, ctl, seconds)
        if w < wall_soil:
            wall_soil, dist = w, float(d.qpos[0])
            timers, report = soil.timers.as_dict(), soil.report
        ctl.reset()
        m2, d2, _ = _rover_scene(False, preset, cell, length, width)
        w = _drive(m2, d2, None, ctl, seconds)
        if w < wall_rigid:
            wall_rigid, dist_rigid = w, float(d2.qpos[0])

    # split run: verify the mirror against the real step, then time it
    split = None
    try:
        steps_chk = 300
        ma, da, sa = _rover_scene(True, preset, cell, length, width)
        mb, db, sb = _rover_scene(True, preset, cell, length, width)
        scratch = dict(mujoco=0.0, contact=0.0, carpet=0.0)
        ca, cb = controllers.ConstantDrive(throttle), controllers.ConstantDrive(throttle)
        _drive(ma, da, sa, ca, steps_chk * ma.opt.timestep)
        _drive(mb, db, sb, cb, steps_chk * mb.opt.timestep, step=lambda: _split_step(sb, scratch))
        dev = float(np.abs(da.qpos - db.qpos).max())
        if dev > 1e-9:
            raise RuntimeError(f"the split step drifts from the coupler's by {dev:.2e} m in "
                               f"{steps_chk} steps (coupler internals changed?)")
        split = dict(wall=np.inf)
        for _ in range(repeat):
            mc, dc, sc = _rover_scene(True, preset, cell, length, width)
            tm = dict(mujoco=0.0, contact=0.0, carpet=0.0)
            cc = controllers.ConstantDrive(throttle)
            w = _drive(mc, dc, sc, cc, seconds, step=lambda: _split_step(sc, tm))
            if w < split["wall"]:
                split = dict(tm, wall=w, dev=dev)
    except Exception as e:  # the coupler is a moving target: report, do not hide
        split = dict(error=f"{type(e).__name__}: {e}")

    return dict(seconds=seconds, wall_soil=wall_soil, wall_rigid=wall_rigid,
                dist=dist, dist_rigid=dist_rigid, timers=timers, split=split,
                grid=report.get("grid"), substeps=report.get("substeps"),
                soil_geoms=report.get("soil_geoms"), length=length)


# --------------------------------------------------------------------------- wheel
def wheel_xml(radius=0.5, width=0.4, load=4900.0, wheel_mass=50.0, timestep=0.002,
              omega=1.0):
    g = 9.81
    carriage = load / g - wheel_mass
    return f"""
<mujoco model="single_wheel">
  <option timestep="{timestep}" integrator="implicitfast" gravity="0 0 -{g}"/>
  <worldbody>
    <body name="carriage" pos="0 0 {radius + 0.002}">
      <joint name="rig_x" type="slide" axis="1 0 0"/>
      <joint name="rig_z" type="slide" axis="0 0 1"/>
      <geom type="box" size=".1 .1 .1" mass="{carriage}" contype="0" conaffinity="0" group="3"/>
      <body name="wheel">
        <joint name="spin" type="hinge" axis="0 1 0"/>
        <geom name="wheel_geom" type="cylinder" zaxis="0 1 0" size="{radius} {width / 2}"
              mass="{wheel_mass}"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="spin_v" joint="spin" kv="20000" forcerange="-20000 20000"/>
  </actuator>
</mujoco>"""


def bench_wheel(preset, cell, seconds, omega=1.0, repeat=3):
    def make():
        m = mujoco.MjModel.from_xml_string(wheel_xml())
        d = mujoco.MjData(m)
        reach = omega * 0.5 * seconds
        soil = attach(m, d, preset=preset, cell=cell, extent=(-1.0, reach + 1.5, -0.6, 0.6))
        return m, d, soil

    m, d, soil = make()
    soil.step(25)                                   # warm-up (compile)
    wall = np.inf
    for _ in range(repeat):
        m, d, soil = make()
        soil.step(250)                              # static sinkage (not timed)
        soil.timers.reset()
        d.ctrl[0] = omega
        n = int(round(seconds / m.opt.timestep))
        x0 = float(d.qpos[m.joint("rig_x").qposadr[0]])
        q0 = float(d.qpos[m.joint("spin").qposadr[0]])
        t0 = time.perf_counter()
        soil.step(n)
        wall = min(wall, time.perf_counter() - t0)
    dx = float(d.qpos[m.joint("rig_x").qposadr[0]]) - x0
    turn = (float(d.qpos[m.joint("spin").qposadr[0]]) - q0) * 0.5
    mujoco.mj_kinematics(m, d)
    sink = -rovers.lowest_point(m, d, [m.geom("wheel_geom").id])
    return dict(cell=cell, wall=wall, rtf=wall / seconds, slip=1 - dx / turn if turn else None,
                sinkage=sink, grid=soil.report["grid"], substeps=soil.substeps,
                timers=soil.timers.as_dict())


# --------------------------------------------------------------------------- main
def _flag(ok):
    return "meets" if ok else "MISSES"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 s runs instead of 10 s / 4 s")
    ap.add_argument("--preset", default="dry_sand")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the fastest is kept")
    ap.add_argument("--throttle", type=float, default=0.6,
                    help="rover4 throttle (0.6 keeps its ~4.5 m in 10 s on the 6 m soil)")
    a = ap.parse_args(argv)
    t_rover = 2.0 if a.quick else 10.0
    t_wheel = 2.0 if a.quick else 4.0

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, mujoco {mujoco.__version__}; serial kernels")
    r = bench_rover(a.preset, 0.02, t_rover, a.throttle, repeat=a.repeat)
    ratio = r["wall_soil"] / r["wall_rigid"]
    rtf = r["wall_soil"] / r["seconds"]
    rtf_rigid = r["wall_rigid"] / r["seconds"]
    t = r["timers"]
    print(f"\n1. rover4, ConstantDrive({a.throttle}), {r['seconds']:.0f} s simulated, "
          f"dt {0.002} s, preset {a.preset}")
    print(f"   soil 6 m x 3 m at 2 cm: grid {r['grid']} (ny, nx), {r['substeps']} substep(s), "
          f"{r['soil_geoms']} soil geoms; drove {r['dist']:.2f} m "
          f"(rigid plane {r['dist_rigid']:.2f} m)")
    print(f"   wall: soil {r['wall_soil']:.3f} s, rigid plane {r['wall_rigid']:.3f} s "
          f"(controller included in both)")
    print(f"   ratio soil/rigid       {ratio:8.2f}   target <= {TARGET['ratio']}: "
          f"{_flag(ratio <= TARGET['ratio'])}")
    print(f"   RTF soil (wall/sim)    {rtf:8.4f}   target <= {TARGET['rover_rtf']}: "
          f"{_flag(rtf <= TARGET['rover_rtf'])}   (rigid plane {rtf_rigid:.4f})")
    print(f"   Chrono SCM HMMWV RTF   {CHRONO['hmmwv_2cm']:8.2f} at 2 cm, "
          f"{CHRONO['hmmwv_5cm']:.2f} at 5 cm "
          f"(published; a heavier vehicle, 4 wheels)")
    rest = r["wall_soil"] - t["mujoco_s"] - t["soil_s"]
    print(f"   soil.timers: mujoco {t['mujoco_s']:.3f} s ({100 * t['share_mujoco']:.1f} %), "
          f"soil (contact + carpet) {t['soil_s']:.3f} s ({100 * t['share_soil']:.1f} %); "
          f"outside them (controller, loop) {rest:.3f} s")
    sp = r["split"]
    if "error" in sp:
        print(f"   contact/carpet split unavailable: {sp['error']}")
    else:
        cs = sp["contact"] + sp["carpet"]
        fc = sp["contact"] / cs if cs else 0.0
        tot = t["mujoco_s"] + t["soil_s"]
        print(f"   split run (pieces called one by one, checked equal to the coupler's step "
              f"to {sp['dev']:.1e} m): mujoco {sp['mujoco']:.3f} s, contact {sp['contact']:.3f} s, "
              f"carpet {sp['carpet']:.3f} s, wall {sp['wall']:.3f} s")
        print(f"   shares of the real run (its soil time apportioned by the split): "
              f"MuJoCo {100 * t['mujoco_s'] / tot:.1f} %, "
              f"contact {100 * fc * t['soil_s'] / tot:.1f} %, "
              f"soil (carpet) {100 * (1 - fc) * t['soil_s'] / tot:.1f} %")

    print(f"\n2. single rigid wheel, r 0.5 m, 0.4 m wide, 4900 N, 1 rad/s, dt 0.002 s, "
          f"{t_wheel:.0f} s simulated, preset {a.preset}")
    print(f"   {'cell':>6} {'grid (ny,nx)':>14} {'subst':>5} {'wall s':>8} {'wall/sim':>9} "
          f"{'Chrono SCM':>10} {'target':>8} {'sinkage mm':>10} {'slip':>6}")
    for cell, key in ((0.02, "wheel_2cm"), (0.05, "wheel_5cm")):
        w = bench_wheel(a.preset, cell, t_wheel, repeat=a.repeat)
        tgt = f"{TARGET['wheel_rtf_2cm']:.2f}" if cell == 0.02 else "-"
        ok = "" if cell != 0.02 else (" " + _flag(w["rtf"] <= TARGET["wheel_rtf_2cm"]))
        slip = f"{w['slip']:.3f}" if w["slip"] is not None else "-"
        print(f"   {cell * 100:4.0f}cm {str(w['grid']):>14} {w['substeps']:>5d} {w['wall']:8.3f} "
              f"{w['rtf']:9.4f} {CHRONO[key]:10.3f} {tgt:>8} {w['sinkage'] * 1e3:10.1f} "
              f"{slip:>6}{ok}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
