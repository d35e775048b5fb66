"""Refinement surface step cost and real-time factor (not a test).

The paper's configuration (§7.2c, §8): 175 x 175 = 30 625 refinement masses
with the paper's set over a 28 x 28 carpet, sampled at 150 Hz (one substep
per sample with the default mass). Measured, warm, as the median of several
runs of 150 steps (one simulated second), in one serial process:

- the bare surface over the carpet (every mass in contact with the carpet);
- the same with four wheels pressing it (the paper's Fig. 15 vehicle), the
  geoms' footprints, underside queries and wrenches included;
- the memory floor: one copy of the state (x, v), which a step must at least
  read and write.

Printed: time per mass per step [ns], wall time per step [µs], real-time
factor (simulated time / wall time) against the target of 100, and the
paper's own figure (25 s per frame, off-line, on an SGI Indigo).

    python bench/bench_refinement.py [--runs 7]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil import geometry as G  # noqa: E402
from mjsoil.refinement import Geoms, paper_configuration  # noqa: E402

ROT_Y = np.array([1.0, 0, 0, 0, 0, -1, 0, 1, 0])
TARGET_RTF = 100.0
PAPER_SECONDS_PER_FRAME = 25.0


def four_wheels(x, y0, width, zb, radius=0.15, half_width=0.08):
    """A four-wheel vehicle's wheels with their lowest points at zb [m]."""
    pos = np.array([[x, y0 - width / 2, zb + radius], [x, y0 + width / 2, zb + radius],
                     [x + 0.6, y0 - width / 2, zb + radius], [x + 0.6, y0 + width / 2, zb + radius]])
    return Geoms(np.full(4, G.CYLINDER), np.tile([radius, half_width, 0.0], (4, 1)), pos,
                 np.tile(ROT_Y, (4, 1)), np.tile([1.0, 0, 0, 0, 1.0 / radius, 0], (4, 1)))


def run(n_steps, with_wheels, runs):
    cfg = paper_configuration()
    s, dt = cfg.surface, cfg.dt
    r_c = s.model.params.r_c
    wheels = [four_wheels(0.3 + 1.5 * k / n_steps, 1.35, 0.8, r_c - 0.01) for k in range(n_steps)]

    def one_second():
        for k in range(n_steps):
            s.step(dt, wheels[k] if with_wheels else None)

    one_second()                                  # compile and warm up
    wall, cpu = [], []
    for _ in range(runs):
        s.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        one_second()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert np.all(np.isfinite(s.state.x))
    return cfg, float(np.median(wall)) / n_steps, float(np.median(cpu)) / n_steps


def memory_floor(cfg, runs=200):
    s = cfg.surface
    snap = s.snapshot()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        snap.copy_into(s.state)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="timed runs of one simulated second")
    args = ap.parse_args(argv)
    n_steps = 150
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs; "
          f"load average {os.getloadavg()[0]:.2f} (other processes share these cores)")
    rows = []
    for with_wheels in (False, True):
        cfg, t_med, t_min = run(n_steps, with_wheels, args.runs)
        s = cfg.surface
        n = s.model.n_masses
        rows.append(("4 wheels pressing" if with_wheels else "bare surface", t_med, t_min, n, cfg))
    cfg = rows[0][4]
    s = cfg.surface
    print(f"paper configuration: {s.shape[0]} x {s.shape[1]} = {s.model.n_masses} masses over a "
          f"{cfg.carpet.model.ny} x {cfg.carpet.model.nx} carpet, mass {s.model.mass * 1e3:.4g} g, "
          f"dt = 1/{1 / cfg.dt:.0f} s, {cfg.substeps} substep(s) per step "
          f"(bound {s.dt_stable * 1e3:.3g} ms)")
    print("median of the runs; wall = elapsed time, cpu = this process's CPU time (what one "
          "core spends when others compete for it)")
    print(f"{'case':<20} {'clock':>5} {'ns/mass/step':>13} {'us/step':>9} {'real-time x':>12} "
          f"{'target 100':>11}")
    for name, t_wall, t_cpu, n, _ in rows:
        for clock, t in (("wall", t_wall), ("cpu", t_cpu)):
            rtf = cfg.dt / t
            print(f"{name:<20} {clock:>5} {t / n * 1e9:13.3f} {t * 1e6:9.1f} {rtf:12.1f} "
                  f"{'met' if rtf >= TARGET_RTF else 'missed':>11}")
    floor = memory_floor(cfg)
    print(f"memory floor: copying the state (x, v) once takes {floor * 1e6:.1f} us "
          f"({floor / s.model.n_masses * 1e9:.3f} ns/mass); the bare step is "
          f"{rows[0][1] / floor:.1f} x that")
    paper_rtf = cfg.dt / PAPER_SECONDS_PER_FRAME
    print(f"paper (§8): refinement of 175 x 175 masses 'off-line at 25 seconds/frame' on a "
          f"Silicon Graphics Indigo; if a frame is one 150 Hz sample, real-time factor "
          f"{paper_rtf:.2e}, i.e. this run is {PAPER_SECONDS_PER_FRAME / rows[0][1]:.3g} x faster "
          f"per sample")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
