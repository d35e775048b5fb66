"""Cost of bulldozing (not a test: a timing is a benchmark, DESIGN §7).

rover4 driving straight at ``--throttle`` on dry sand (6 m x 3 m, 2 cm cells,
``soil.step(10)`` per call) for ``--seconds``, with ``bulldozing`` off and on,
in one run: wall time per physics step, the same-run ratio on/off, the
chassis distance and mean wheel sinkage (each off and on), the volume moved
to berms and the soil's energy check at the end. Each case is run
``--repeat`` times and the fastest kept.

    python bench/bench_bulldozing.py [--seconds 4] [--repeat 2] [--throttle 0.6]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.cosim.coupler import attach  # noqa: E402
from mjsoil.vehicles import rovers  # noqa: E402


def once(bulldozing, seconds, throttle):
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", extent=(-1.0, 5.0, -1.5, 1.5), cell=0.02,
                  bulldozing=bulldozing)
    soil.step(10)                        # compile / load outside the timing
    d.ctrl[:] = throttle
    n = int(round(seconds / m.opt.timestep / 10))
    x0 = float(d.qpos[0])
    t0 = time.perf_counter()
    for _ in range(n):
        soil.step(10)
    wall = time.perf_counter() - t0
    soil.check_soil_energy()
    sink = float(soil.carpet.sinkage().max())
    bz = soil.bulldozing
    return dict(us_per_step=1e6 * wall / (10 * n), distance=float(d.qpos[0]) - x0,
                max_rut=sink, berm_cm3=(bz.displaced_volume * 1e6 if bz else 0.0),
                work_J=(bz.work if bz else 0.0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--throttle", type=float, default=0.6)
    a = ap.parse_args()
    res = {}
    for on in (False, True):
        runs = [once(on, a.seconds, a.throttle) for _ in range(a.repeat)]
        res[on] = min(runs, key=lambda r: r["us_per_step"])
        r = res[on]
        print(f"bulldozing {'on ' if on else 'off'}: {r['us_per_step']:.1f} us/step, "
              f"distance {r['distance']:.3f} m, deepest rut {1e3 * r['max_rut']:.1f} mm, "
              f"berms {r['berm_cm3']:.0f} cm^3, pushing work {r['work_J']:.2f} J")
    print(f"ratio on/off (same run): {res[True]['us_per_step'] / res[False]['us_per_step']:.3f}")


if __name__ == "__main__":
    main()
