"""Cost of the hybrid soil (carpet + an agglomerate patch at the bank's
edge) against the all-carpet and the all-grain versions of the same scene
(:mod:`mjsoil.tools.bank`: the marsokhod at full throttle up a 12 cm bank;
the all-grain version is the whole bank and the ground under the drive, 0.26 m
deep, in 2 cm grains).

Prints, per variant, the grains, the wall and thread-CPU time per simulated
second of the physics (soil + MuJoCo, no rendering) over ``--seconds`` after
a warm-up step, the thread CPU per grain-substep (everything in the step
counted: carpet, MuJoCo and contacts too), and the same-run ratios against
the all-carpet scene. The results of the scene (distance, pitch, collapse)
are ``mjsoil bank``'s table.

    python bench/bench_hybrid.py [--seconds 0.5]
"""
import argparse
import time

from mjsoil.tools import bank
from mjsoil.vehicles import controllers


def measure(variant, seconds):
    model, data, soil, info = bank.build(variant, video=False)
    ctl = controllers.make("constant_drive", model)
    n = max(1, int(round(seconds / model.opt.timestep)))
    data.ctrl[:] = ctl(data.time, model, data)
    soil.step(5)                                  # warm: compiled, caches loaded
    w, c = time.perf_counter(), time.thread_time()
    for _ in range(n):
        data.ctrl[:] = ctl(data.time, model, data)
        soil.step(1)
    w, c = time.perf_counter() - w, time.thread_time() - c
    sim = n * model.opt.timestep
    grains = soil.soil.n if hasattr(soil, "grains") else 0
    sub = getattr(soil, "substeps", None) if grains else None
    return dict(variant=variant, grains=grains, wall_over_sim=w / sim, cpu_over_sim=c / sim,
                grain_substeps=sub, ns_per_grain_substep=1e9 * c / (n * sub * grains)
                if grains else None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5, help="simulated seconds per variant")
    a = ap.parse_args()
    rows = [measure(v, a.seconds) for v in ("carpet", "hybrid", "grains")]
    base = rows[0]
    print(f"{'variant':8s} {'grains':>7s} {'substeps':>8s} {'wall/sim':>9s} {'cpu/sim':>9s} "
          f"{'ns/grain-substep':>17s} {'wall x carpet':>14s} {'cpu x carpet':>13s}")
    for r in rows:
        ns = "-" if r["ns_per_grain_substep"] is None else f"{r['ns_per_grain_substep']:.0f}"
        print(f"{r['variant']:8s} {r['grains']:7d} {r['grain_substeps'] or '-':>8} "
              f"{r['wall_over_sim']:9.2f} {r['cpu_over_sim']:9.2f} {ns:>17s} "
              f"{r['wall_over_sim'] / base['wall_over_sim']:14.1f} "
              f"{r['cpu_over_sim'] / base['cpu_over_sim']:13.1f}")


if __name__ == "__main__":
    main()
