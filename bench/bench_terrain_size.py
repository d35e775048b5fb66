"""Terrain size against cost: dense and tiled storage (issue #12.3; not a
test: a timing is a benchmark, DESIGN §7).

The same car (rover4, full throttle straight on, 2 ms step, dry sand at
2 cm cells) on square terrains of 10 m, 80 m and 1 km, in one run:

1. attach time [s] (wall) and the storage ``attach`` chose (auto);
2. per-step cost [us per physics step]: thread CPU time of ``soil.step``
   (MuJoCo, the soil, the energy check and the window's shifts: all of
   it) over ``--seconds`` of driving after 1 s of warm-up, the fastest of
   ``--repeat`` runs (the machine is shared), and the soil's own share
   (``soil.timers.soil``, wall inside the compiled step); ratios to the
   10 m terrain, same run;
3. the drive on the 1 km terrain: ``--distance`` metres (default 1000),
   the per-step cost over each tenth of it, the window's shifts and their
   CPU time;
4. memory of the store per touched node [B] (every tile saved, its real
   bytes: buffers and Python objects), and bytes of the dense grid per
   node for comparison.

``--dense`` also runs the dense storage on the 80 m terrain (2.8 GB,
several seconds to attach) to show what the per-step cost does there.

    python bench/bench_terrain_size.py [--quick] [--seconds 4] [--distance 1000] [--dense]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.cosim.coupler import attach, BYTES_PER_CELL  # noqa: E402
from mjsoil.soil.carpet import carpet_bytes  # noqa: E402
from mjsoil.vehicles import controllers, rovers  # noqa: E402

CELL = 0.02


def scene(side, storage="auto"):
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    soil = attach(m, d, preset="dry_sand", cell=CELL, storage=storage,
                  extent=(-1.0, side - 1.0, -side / 2, side / 2))
    return m, d, soil, time.perf_counter() - t0


def drive(m, d, soil, seconds, ctl):
    """CPU time [s] of soil.step over ``seconds`` of driving (10 steps per
    controller call) and the soil's own timer over it [s]."""
    n = int(round(seconds / m.opt.timestep)) // 10
    soil.timers.reset()
    cpu = 0.0
    for _ in range(n):
        d.ctrl[:] = ctl(d.time, m, d)
        t0 = time.thread_time()
        soil.step(10)
        cpu += time.thread_time() - t0
    return cpu, soil.timers.soil, n * 10


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="2 s per terrain, a 60 m drive")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--distance", type=float, default=1000.0)
    ap.add_argument("--dense", action="store_true", help="also the 80 m terrain stored dense")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per terrain (fastest kept)")
    a = ap.parse_args()
    if a.quick:
        a.seconds, a.distance = 2.0, 60.0
    ctl = controllers.ConstantDrive(1.0)
    # warm-up: compile or load every kernel outside the timings
    m, d, soil, _ = scene(4.0, "dense")
    drive(m, d, soil, 0.1, ctl)
    m, d, soil, _ = scene(30.0, "tiled")
    drive(m, d, soil, 2.5, ctl)
    soil.shift_window(0, 1)           # (the shift's own kernels)
    drive(m, d, soil, 0.1, ctl)
    cases = [(10.0, "auto"), (80.0, "auto"), (1000.0, "auto")]
    if a.dense:
        cases.insert(2, (80.0, "dense"))
    print(f"rover4, full throttle, dry sand, cell {CELL} m, {a.seconds} s timed after 1 s warm-up")
    print(f"{'terrain':>9} {'storage':>8} {'grid':>15} {'window':>11} {'attach s':>9} "
          f"{'us/step':>8} {'soil us':>8} {'x10m':>6} {'shifts':>6} {'shift ms':>8}")
    base = None
    keep = None
    def timed(side, storage):
        best = None
        for _ in range(a.repeat):
            m, d, soil, ta = scene(side, storage)
            drive(m, d, soil, 1.0, ctl)
            cpu, s_soil, n = drive(m, d, soil, a.seconds, ctl)
            if best is None or cpu < best[0]:
                best = (cpu, s_soil, n, ta, m, d, soil)
        return best

    for side, storage in cases:
        cpu, s_soil, n, ta, m, d, soil = timed(side, storage)
        per = cpu / n * 1e6
        base = per if base is None else base
        t = soil.tiles
        win = f"{t.shape[0]}x{t.shape[1]}" if t is not None else "-"
        g = soil.report["grid"]
        print(f"{side:>8.0f}m {soil.report['storage']:>8} {g[0]:>7}x{g[1]:<7} {win:>11} "
              f"{ta:>9.3f} {per:>8.1f} {s_soil / n * 1e6:>8.1f} {per / base:>6.2f} "
              f"{t.shifts if t else 0:>6} {t.shift_time * 1e3 if t else 0:>8.1f}")
        if side == 1000.0:
            keep = (m, d, soil)
        else:
            del soil
    m, d, soil = keep
    t = soil.tiles
    # the long drive on the 1 km terrain
    x0 = float(d.qpos[0])
    print(f"\n1 km terrain: driving {a.distance:.0f} m from x = {x0:.2f} m "
          f"(per-step CPU cost over each tenth)")
    print(f"{'x from m':>9} {'to m':>8} {'steps':>7} {'us/step':>8} {'x10m':>6} {'shifts':>6} "
          f"{'shift us/step':>13} {'records':>7}")
    seg = a.distance / 10
    n_all = cpu_all = 0
    t_wall = time.perf_counter()
    for k in range(10):
        goal = x0 + seg * (k + 1)
        cpu = 0.0
        n = 0
        s0, st0 = t.shifts, t.shift_time
        xa = float(d.qpos[0])
        while d.qpos[0] < goal:
            d.ctrl[:] = ctl(d.time, m, d)
            c0 = time.thread_time()
            soil.step(10)
            cpu += time.thread_time() - c0
            n += 10
            if d.time > 4 * a.distance + 100:
                raise RuntimeError(f"the rover stalled at x = {d.qpos[0]:.2f} m")
        n_all += n; cpu_all += cpu
        print(f"{xa:>9.1f} {float(d.qpos[0]):>8.1f} {n:>7} {cpu / n * 1e6:>8.1f} "
              f"{cpu / n * 1e6 / base:>6.2f} "
              f"{t.shifts - s0:>6} {(t.shift_time - st0) / n * 1e6:>13.2f} {len(t.records):>7}")
    sh = t.shift_time
    print(f"drive: {n_all} steps, {cpu_all / n_all * 1e6:.1f} us/step CPU "
          f"({cpu_all / base / n_all * 1e6:.2f} x the 10 m terrain's), simulated "
          f"{n_all * m.opt.timestep:.0f} s in {time.perf_counter() - t_wall:.0f} s wall, "
          f"rover at x = {d.qpos[0]:.1f} m, y = {d.qpos[1]:.2f} m")
    drive_cpu = sum(t.shift_parts.values())
    print("shifts: " + ", ".join(f"{k} {v / t.shifts * 1e3:.2f}" for k, v in
                                 t.shift_parts.items()) + f" ms CPU per shift ({t.shifts} "
          f"shifts, one per {n_all / max(t.shifts, 1):.0f} steps); without them "
          f"{(cpu_all - drive_cpu) / n_all * 1e6:.1f} us/step")
    # the shared machine's load drifts: the 10 m terrain again, after the drive
    cpu2, _, n2, *_ = timed(10.0, "auto")
    base2 = cpu2 / n2 * 1e6
    print(f"10 m terrain again after the drive: {base2:.1f} us/step (before: {base:.1f}); "
          f"the drive {cpu_all / n_all * 1e6 / base2:.2f} x this one")
    c0 = time.thread_time()
    t.save_all()
    dt_save = time.thread_time() - c0
    nb, nt = t.store_bytes(), t.touched_nodes()
    dense_b = (carpet_bytes(1, 1000, 1000) + BYTES_PER_CELL * 1000 * 1000) / 1e6
    print(f"\nstore: {len(t.records)} tiles, {nt} touched nodes, {nb / 1e6:.2f} MB: "
          f"{nb / max(nt, 1):.1f} B per touched node (target <= 100; dense storage: "
          f"{dense_b:.0f} B per node); saving the window's {t.shape[0] * t.shape[1]} nodes "
          f"took {dt_save * 1e3:.1f} ms CPU")


if __name__ == "__main__":
    main()
