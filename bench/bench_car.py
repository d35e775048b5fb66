"""A user's own car on the soil against MuJoCo's rigid plane: cost per physics
step (not a test: a timing is a benchmark, DESIGN §7; issue #12 item 4).

Two cars written here in MJCF, not the bundled rovers (the project's own
benches tune for those): a free chassis box and four wheels on hinge joints,
each spun by a motor at constant throttle (``ctrl`` set by a plain Python
controller, as a user would), wheel joints damped so that the car reaches a
steady speed in the 10 s it drives:

- ``car03``: wheels 0.3 m radius, 0.16 m wide, 1.5 m wheelbase, 1.2 m track,
  400 kg in all (the size of the car the issue measured at 3.0x; not that
  car itself, whose MJCF is not in the project);
- ``car045``: bigger, wider wheels, 0.45 m radius, 0.30 m wide, 1.8 m
  wheelbase, 1.5 m track, 700 kg in all;
- ``car035`` (not in the default ``--cars``: a car no optimisation was
  tuned on, to check a speed-up carries over): 0.35 m radius, 0.20 m wide,
  1.6 m wheelbase, 1.3 m track, 800 kg in all (its wheel faces, y = ±0.55,
  ±0.75 m, lie between the 2 cm grid's node rows).

Each car drives on the soil (``attach``: preset ``--preset``, 2 cm cells
(``--cell``), a soil from 1 m behind the rear axle to 15 m ahead of the
start, 4 m wide: the cars drive 8-11 m on it in 10 s; the model's floor
plane stops colliding) and on the rigid
plane (the same model, its floor on), same controller, same 2 ms step, in
the same run; each case is run ``--repeat`` times and the fastest kept (the
machine is shared). Both wall time (``time.perf_counter``) and this
thread's CPU time (``time.thread_time``: what other processes on the
machine do not inflate) are printed, with the ratio soil/rigid of each, the
time per physics step in MuJoCo, in the contacts and in the carpet
(``soil.timers``, measured inside the compiled step), the soil's grid, and
rover4's figure from bench/bench_rover.py beside them.

The controller is called at every physics step (``soil.step(1)`` against
``mujoco.mj_step(m, d)``: a user's loop) and, second, at 50 Hz
(``soil.step(10)`` against ``mj_step(m, d, 10)``: the physics alone).

On a shared machine wall time is inflated by whatever else runs (the
process waits for a core); the thread CPU time is not (it still feels the
caches the others evict): read the CPU ratio there.

    python bench/bench_car.py [--quick] [--repeat 3] [--preset dry_sand] [--cars car03,car045,car035]
                              [--cell 0.02] [--every 1,10] [--no-rover4]
    python bench/bench_car.py --breakdown [--quick] [--y-offset 0.01]

``--breakdown`` splits each car's cost per physics step instead (soil and
rigid interleaved in one process, this thread's CPU time): the substeps and
the stiffness whose stability bound sets them, the masses integrated per
substep and those in contact, MuJoCo / contact / carpet (ns per
mass-substep and per row) / the rest.

car03's wheel faces (y = ±0.52, ±0.68 m) lie exactly on node rows of the
2 cm grid: a row of masses then touches each wheel's flat face along the
whole chord, and the contact box (hence the domain) is 17 columns long
instead of 9 (``--y-offset 0.01`` moves the grid half a cell: 1368 -> 835
masses integrated, 0.78x the cost, and the car drives 2.02 m in 3 s instead
of 1.92, sinkage 69.8 mm instead of 75.7).

Where car03's step goes (session 8, components timed alone on its state
after 1.5 s, fastest of many, a loaded machine): the carpet's four domains
~38 us (elastic soil at rest costs ~200 ns per row and ~7 ns per mass; the
car's domain rows cost ~3x that: every row compacts, 4-10 plastic anchors
a row through the scalar fix-up, whose hardening exp(n ln S) alone is
~12 ns each, ~4-5 us a substep), the contacts ~32 us with their reactions
(the pass over the footprints' 702 cells ~12 us, the shadow pass ~2-4 us,
the tangential laws and their bookkeeping ~9 us, of which the laws 1.7
us). No mass of a domain is
ever at an exact fixed point (bench/sleep_census.py), and the domains'
margins cost little: ``margin_cells=(2, 2)`` instead of (2, 8) is 0.875x
car03's cost (drove -0.03 %, sinkage unchanged), 1.0x car035's.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.cosim.coupler import attach  # noqa: E402
from mjsoil.soil import _carpet_kernel as K  # noqa: E402
from mjsoil.soil.carpet import SAFETY  # noqa: E402
from mjsoil.vehicles import controllers  # noqa: E402

#: the project's target and goal for soil/rigid (issue #12 item 4)
TARGET, GOAL = 2.0, 1.5

#: name -> (wheel radius [m], wheel width [m], wheelbase [m], track [m],
#: chassis mass [kg], wheel mass [kg], motor gear [N m], wheel damping [N m s])
CARS = {
    "car03": (0.30, 0.16, 1.5, 1.2, 340.0, 15.0, 200.0, 25.0),
    "car045": (0.45, 0.30, 1.8, 1.5, 580.0, 30.0, 350.0, 45.0),
    "car035": (0.35, 0.20, 1.6, 1.3, 680.0, 30.0, 300.0, 35.0),
}


def car_xml(radius, width, wheelbase, track, chassis_mass, wheel_mass, gear, damping,
            timestep=0.002):
    """A four-wheel car in MJCF: chassis box on a free joint, wheel centres
    ``radius`` above the ground plane z = 0 (the car starts touching it),
    motors ``drive_*`` (ctrl in [-1, 1], torque ``gear`` ctrl [N m])."""
    z = radius + 0.005
    hx, hy, hz = 0.5 * wheelbase + 0.3, 0.5 * track - 0.5 * width - 0.05, 0.15
    wheels, motors = [], []
    for name, sx, sy in (("fl", 1, 1), ("fr", 1, -1), ("rl", -1, 1), ("rr", -1, -1)):
        px, py = sx * 0.5 * wheelbase, sy * 0.5 * track
        wheels.append(f"""
      <body name="wheel_{name}" pos="{px} {py} 0">
        <joint name="spin_{name}" type="hinge" axis="0 1 0" damping="{damping}"/>
        <geom name="wheel_{name}" type="cylinder" size="{radius} {0.5 * width}"
              euler="90 0 0" mass="{wheel_mass}" friction="0.8"/>
      </body>""")
        motors.append(f'<motor name="drive_{name}" joint="spin_{name}" gear="{gear}" '
                      f'ctrlrange="-1 1" ctrllimited="true"/>')
    return f"""<mujoco model="user_car">
  <option timestep="{timestep}" integrator="Euler"/>
  <worldbody>
    <geom name="floor" type="plane" size="50 50 0.1" friction="0.8"/>
    <body name="chassis" pos="0 0 {z}">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="{hx} {hy} {hz}" pos="0 0 0.2"
            mass="{chassis_mass}"/>{''.join(wheels)}
    </body>
  </worldbody>
  <actuator>
    {' '.join(motors)}
  </actuator>
</mujoco>"""


def _scene(car, soil_on, preset, cell, length, width, y_offset=0.0):
    m = mujoco.MjModel.from_xml_string(car_xml(*CARS[car]))
    d = mujoco.MjData(m)
    soil = None
    if soil_on:
        # the car starts 1 m from the soil's rear edge, centred across it (the
        # grid moved by y_offset [m] across the car)
        soil = attach(m, d, preset=preset, cell=cell,
                      extent=(-1.0 - 0.5 * CARS[car][2], length - 1.0, -width / 2 + y_offset,
                              width / 2 + y_offset))
    return m, d, soil


def _drive(m, d, soil, throttle, seconds, every):
    """Constant throttle for ``seconds``, the controller (a Python function
    writing ``ctrl``) called every ``every`` physics steps; returns
    (wall [s], this thread's CPU time [s])."""
    n = int(round(seconds / m.opt.timestep)) // every

    def ctl(t):
        return throttle

    w0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n):
        d.ctrl[:] = ctl(d.time)
        if soil is not None:
            soil.step(every)
        else:
            mujoco.mj_step(m, d, every)
    return time.perf_counter() - w0, time.thread_time() - c0


def bench_car(car, preset, cell, seconds, throttle, every, length=16.0, width=4.0, repeat=3):
    m, d, soil = _scene(car, True, preset, cell, length, width)
    _drive(m, d, soil, throttle, 0.05, every)               # warm-up (compile or load)
    best = dict(wall_soil=np.inf, cpu_soil=np.inf, wall_rigid=np.inf, cpu_rigid=np.inf)
    for _ in range(repeat):
        m, d, soil = _scene(car, True, preset, cell, length, width)
        w, c = _drive(m, d, soil, throttle, seconds, every)
        if w < best["wall_soil"]:
            best.update(wall_soil=w, dist=float(d.qpos[0]), timers=soil.timers.as_dict(),
                        grid=soil.report["grid"], substeps=soil.substeps,
                        nrect=soil.nrect, sink=-float(soil.carpet.state.u[2, -1].min()))
        best["cpu_soil"] = min(best["cpu_soil"], c)
        m2, d2, _ = _scene(car, False, preset, cell, length, width)
        w, c = _drive(m2, d2, None, throttle, seconds, every)
        if w < best["wall_rigid"]:
            best.update(wall_rigid=w, dist_rigid=float(d2.qpos[0]))
        best["cpu_rigid"] = min(best["cpu_rigid"], c)
    best.update(seconds=seconds, dt=float(m.opt.timestep), every=every)
    return best


def _rover4(preset, seconds, every, repeat):
    """rover4 as bench/bench_rover.py runs it (its 6 m x 3 m soil at 2 cm),
    wall and thread CPU time, best of ``repeat``."""
    sys.path.insert(0, os.path.dirname(__file__))
    import bench_rover as br
    ctl = controllers.ConstantDrive(0.6)
    m, d, soil = br._rover_scene(True, preset, 0.02, 6.0, 3.0)
    br._drive(m, d, soil, ctl, 0.05, every)
    out = dict(wall_soil=np.inf, cpu_soil=np.inf, wall_rigid=np.inf, cpu_rigid=np.inf)
    for _ in range(repeat):
        for on in (True, False):
            ctl.reset()
            m, d, soil = br._rover_scene(on, preset, 0.02, 6.0, 3.0)
            c0 = time.thread_time()
            w = br._drive(m, d, soil, ctl, seconds, every)
            c = time.thread_time() - c0
            k = "soil" if on else "rigid"
            if on and w < out["wall_soil"]:
                out["timers"] = soil.timers.as_dict()
            out[f"wall_{k}"] = min(out[f"wall_{k}"], w)
            out[f"cpu_{k}"] = min(out[f"cpu_{k}"], c)
    return out


def _stiffest(soil):
    """What sets the soil's substeps: the highest of the carpet's squared
    frequencies (anchor, neighbour links, vertical and in-plane) and the
    explicit tangential contact spring's [rad^2/s^2], by name."""
    cm = soil.carpet.model
    c = cm.const
    mass = c[K.C_MASS]
    kvf = 1.0 if cm.nl == 1 else 4.0
    w2 = {"anchor k_vert": kvf * cm.kv_l.max() / mass,
          "edge links": (4 * c[K.C_GX] + 4 * c[K.C_GY]) / mass,
          "anchor k_horiz": kvf * c[K.C_KH] / mass,
          "in-plane links": (4 * c[K.C_KPX] + 4 * c[K.C_KPY]) / mass,
          "tangential contact k_t": 4.0 * soil.kt * cm.cell_area / mass}
    name = max(w2, key=w2.get)
    return name, w2[name], cm.stable_dt()


def breakdown(car, preset, cell, seconds=3.0, throttle=0.6, block=25, length=16.0, width=4.0,
              y_offset=0.0):
    """car's cost per physics step, split, in one process: soil and rigid
    runs interleaved in blocks of ``block`` steps (``step(block)``), this
    thread's CPU time per block; the soil run's in-kernel phase timers
    (MuJoCo, contact, carpet: inside the compiled step, this thread's CPU
    time too) and its active domains. The first third of the drive (the car
    speeding up) is left out. Returns medians per physics step."""
    m, d, soil = _scene(car, True, preset, cell, length, width, y_offset)
    # the phase timers read this thread's CPU time (each reading a system
    # call, ~0.2 us: a few per step, counted in the phases they end)
    soil._ts[2] = time.CLOCK_THREAD_CPUTIME_ID
    m2, d2, _ = _scene(car, False, preset, cell, length, width)
    n = int(round(seconds / m.opt.timestep)) // block
    rows = []
    for k in range(n):
        d.ctrl[:] = throttle
        a0 = soil.timers.as_dict()
        c0 = time.thread_time()
        soil.step(block)
        c_soil = time.thread_time() - c0
        a1 = soil.timers.as_dict()
        d2.ctrl[:] = throttle
        c0 = time.thread_time()
        mujoco.mj_step(m2, d2, block)
        c_rigid = time.thread_time() - c0
        rect = soil.rects[:soil.nrect]
        masses = int(((rect[:, 1] - rect[:, 0]) * (rect[:, 3] - rect[:, 2])).sum())
        rows.append((c_soil / block, c_rigid / block,
                     (a1["mujoco_s"] - a0["mujoco_s"]) / block,
                     (a1["contact_s"] - a0["contact_s"]) / block,
                     (a1["carpet_s"] - a0["carpet_s"]) / block,
                     masses * soil.carpet.model.nl, int((soil.cgeom >= 0).sum()),
                     int((rect[:, 1] - rect[:, 0]).sum()), soil.nrect))
    r = np.median(np.array(rows[n // 3:], dtype=float), axis=0)
    name, w2, dt_stable = _stiffest(soil)
    return dict(cpu_soil=r[0], cpu_rigid=r[1], mujoco=r[2], contact=r[3], carpet=r[4],
                masses=r[5], contact_masses=r[6], rows=r[7], nrect=r[8], dist=float(d.qpos[0]),
                sink=-float(soil.carpet.state.u[2, -1].min()),
                substeps=soil.substeps, stiffest=name, w2=w2, dt_stable=dt_stable,
                dt=float(m.opt.timestep))


def _breakdown_lines(car, b):
    sub = b["substeps"]
    mass_sub = b["masses"] * sub
    print(f"   {car}: {1e6 * b['cpu_soil']:.1f} us CPU per physics step on the soil, "
          f"{1e6 * b['cpu_rigid']:.1f} on the rigid plane: soil/rigid "
          f"{b['cpu_soil'] / b['cpu_rigid']:.2f}; drove {b['dist']:.3f} m, deepest mass "
          f"{1e3 * b['sink']:.2f} mm")
    print(f"      substeps {sub}: stability bound {1e3 * b['dt_stable']:.3f} ms (x SAFETY "
          f"{SAFETY}) against the {1e3 * b['dt']:g} ms step, set by the {b['stiffest']} "
          f"(omega {math.sqrt(b['w2']):.0f} rad/s)")
    print(f"      masses integrated per substep {b['masses']:.0f} in {b['nrect']:.0f} domain(s), "
          f"{b['rows']:.0f} rows; in contact {b['contact_masses']:.0f}")
    print(f"      in-kernel (median block, thread CPU) per physics step: "
          f"MuJoCo {1e6 * b['mujoco']:.1f} us, contact (poses, footprints, laws, domains, "
          f"reactions) {1e6 * b['contact']:.1f} us, carpet {1e6 * b['carpet']:.1f} us = "
          f"{1e9 * b['carpet'] / max(mass_sub, 1):.1f} ns per mass-substep "
          f"({1e9 * b['carpet'] / max(b['rows'] * sub, 1):.0f} ns per row-substep); rest "
          f"(the call, Python, energy checks) "
          f"{1e6 * (b['cpu_soil'] - b['mujoco'] - b['contact'] - b['carpet']):.1f} us")


def _line(name, r):
    t = r["timers"]
    n = t["steps"]
    ratio_w = r["wall_soil"] / r["wall_rigid"]
    ratio_c = r["cpu_soil"] / r["cpu_rigid"]
    flag = "goal" if ratio_w <= GOAL else ("target" if ratio_w <= TARGET else "MISSES")
    rest = r["wall_soil"] - t["mujoco_s"] - t["soil_s"]
    print(f"   {name:8s} {ratio_w:6.2f} {ratio_c:6.2f}  {flag:6s} "
          f"{1e6 * r['wall_soil'] / n:7.1f} {1e6 * r['wall_rigid'] / n:7.1f} "
          f"{1e6 * t['mujoco_s'] / n:7.1f} {1e6 * t['contact_s'] / n:7.1f} "
          f"{1e6 * t['carpet_s'] / n:7.1f} {1e6 * rest / n:7.1f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 s drives instead of 10 s")
    ap.add_argument("--preset", default="dry_sand")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the fastest is kept")
    ap.add_argument("--throttle", type=float, default=0.6)
    ap.add_argument("--cars", default="car03,car045")
    ap.add_argument("--no-rover4", action="store_true", help="skip rover4's figure")
    ap.add_argument("--every", default="1,10", help="controller periods [physics steps]")
    ap.add_argument("--cell", type=float, default=0.02, help="soil cell size [m] of the cars")
    ap.add_argument("--breakdown", action="store_true",
                    help="only each car's cost split (thread CPU, interleaved blocks)")
    ap.add_argument("--y-offset", type=float, default=0.0,
                    help="[m] the breakdown's soil grid moved across the car: car03's wheel "
                         "faces (y = +-0.52, +-0.68 m) lie on node rows of the 2 cm grid; "
                         "0.01 moves them half a cell off")
    a = ap.parse_args(argv)
    seconds = 3.0 if a.quick else 10.0
    cars = [c for c in a.cars.split(",") if c]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, mujoco {mujoco.__version__}; serial kernels; "
          f"preset {a.preset}, cars on {100 * a.cell:g} cm cells (rover4 on 2 cm), "
          f"throttle {a.throttle}, {seconds:.0f} s driven, best of {a.repeat}")
    for c in cars:
        r, w, wb, tr, mc, mw, gear, damp = CARS[c]
        print(f"   {c}: wheels r {r} m, {w} m wide, wheelbase {wb} m, track {tr} m, "
              f"{mc + 4 * mw:.0f} kg, motors {gear} N m at ctrl 1, wheel damping {damp} N m s")
    if a.breakdown:
        print("\ncost per physics step, split (soil and rigid interleaved in blocks of 25 "
              "steps, medians over the last two thirds of the drive)")
        for c in cars:
            _breakdown_lines(c, breakdown(c, a.preset, a.cell, seconds, a.throttle,
                                          y_offset=a.y_offset))
        return 0
    for every in (int(e) for e in a.every.split(",")):
        rate = 1.0 / (every * 0.002)                # the cars' and rover4's 2 ms step
        print(f"\ncontroller at {rate:.0f} Hz (every {every} physics step(s)); per physics "
              f"step [us, wall]: soil run, rigid run, and the soil run's MuJoCo / contact / "
              f"carpet / rest (Python, controller, call)")
        print(f"   {'case':8s} {'wall':>6} {'cpu':>6}  {'':6s} {'soil':>7} {'rigid':>7} "
              f"{'mujoco':>7} {'contact':>7} {'carpet':>7} {'rest':>7}   (soil/rigid: wall, "
              f"thread CPU)")
        details = []
        for c in cars:
            r = bench_car(c, a.preset, a.cell, seconds, a.throttle, every, repeat=a.repeat)
            _line(c, r)
            details.append(f"   {c}: grid {r['grid']} (ny, nx), {r['substeps']} substep(s), "
                           f"{r['nrect']} domain(s) at the end, drove {r['dist']:.2f} m "
                           f"(rigid {r['dist_rigid']:.2f} m), deepest mass "
                           f"{1e3 * r['sink']:.1f} mm")
        if not a.no_rover4:
            _line("rover4", _rover4(a.preset, seconds, every, a.repeat))
        print("\n".join(details))
    return 0


if __name__ == "__main__":
    sys.exit(main())
