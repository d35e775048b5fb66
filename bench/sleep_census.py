"""Could masses in the active domains sleep exactly? A census on a car (not
a test: a measurement behind a performance choice; issue #12 item 4).

A mass could be skipped with bit-identical results only where its step is
an exact fixed point: its whole state (displacement, velocity, compaction
and hardening, excavation, slip, its links' plastic offsets) the same bits
after the step as before. This drives a car of bench/bench_car.py on the
soil for ``--warm`` seconds, then steps it ``--steps`` times one physics
step at a time and counts, over the masses integrated at each step (the
active domains), those whose state did not change by a bit, those at
exactly zero velocity, and the speeds of those out of contact (quantiles
[m/s]).

    python bench/sleep_census.py [--car car03] [--warm 1.5] [--steps 20]

Session 8 (dry sand, 2 cm, after 1.5 s, 20 steps): car03 0 of 26 447
mass-steps bit-fixed, none at v = 0, the speeds out of contact from 5e-10
to 0.27 m/s (quantiles 10/50/90 %: 7e-7, 6e-5, 6e-3 m/s); car035 0 of
22 988, median 5.5e-4 m/s. The implicit anchor viscosity scales a velocity
down, never to zero, and the masses at a domain's border move on: no mass
of a domain is at an exact fixed point, so exact sleeping has nothing to
skip.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import bench_car as bc  # noqa: E402

FIELDS = ("u", "vel", "S", "H", "E", "slip", "px", "py", "hx", "hy")


def census(car="car03", warm=1.5, steps=20, preset="dry_sand", cell=0.02):
    m, d, soil = bc._scene(car, True, preset, cell, 16.0, 4.0)
    d.ctrl[:] = 0.6
    soil.step(int(round(warm / m.opt.timestep)))
    st = soil.carpet.state
    integrated = fixed = at_rest = 0
    speeds = []
    for _ in range(steps):
        before = {k: getattr(st, k).copy() for k in FIELDS}
        soil.step(1)
        same = np.ones(st.S.shape[1:], bool)
        for k in FIELDS:
            a, b = before[k], getattr(st, k)
            same &= (a == b).reshape((-1,) + a.shape[-2:]).all(axis=0)
        zero_v = (st.vel == 0.0).reshape((-1,) + st.S.shape[1:]).all(axis=0)
        sp = np.abs(st.vel).sum(axis=0).max(axis=0)
        free = soil.cgeom < 0
        for j0, j1, i0, i1 in soil.rects[:soil.nrect]:
            integrated += (j1 - j0) * (i1 - i0)
            fixed += int(same[j0:j1, i0:i1].sum())
            at_rest += int(zero_v[j0:j1, i0:i1].sum())
            speeds.append(sp[j0:j1, i0:i1][free[j0:j1, i0:i1]])
    speeds = np.concatenate(speeds)
    return integrated, fixed, at_rest, speeds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--car", default="car03", choices=sorted(bc.CARS))
    ap.add_argument("--warm", type=float, default=1.5, help="[s] driven before the census")
    ap.add_argument("--steps", type=int, default=20)
    a = ap.parse_args(argv)
    n, fixed, rest, sp = census(a.car, a.warm, a.steps)
    q = np.quantile(sp, [0.0, 0.1, 0.5, 0.9, 1.0])
    print(f"{a.car} after {a.warm:g} s, {a.steps} steps: {n} mass-steps integrated, "
          f"{fixed} bit-fixed (whole state unchanged), {rest} at v = 0")
    print("speeds out of contact [m/s], quantiles 0/10/50/90/100 %: "
          + " ".join(f"{v:.1e}" for v in q))
    return 0


if __name__ == "__main__":
    sys.exit(main())
