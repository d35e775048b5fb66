"""Carpet step cost per mass, beside the memory floor (not a test).

For the 3D carpet at 28x28, 256x256 and 1024x1024 and the paper's 200-mass 2D
chain: time per mass per step of one serial carpet step (all links active,
soil loaded so that links yield), the time to copy the carpet's state arrays
once (the memory floor: a step must at least read and write its state), and
their ratio — all measured in the same run.

    python bench/bench_carpet.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.carpet import Carpet  # noqa: E402


def _median_time(fn, repeat, min_time=0.2):
    times = []
    t_end = time.perf_counter() + min_time
    while len(times) < repeat or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if len(times) > 2000:
            break
    return float(np.median(times))


def bench(shape, dims, preset, repeat, dtype=np.float64):
    nx, ny = shape
    cell = 0.02
    ext = (0.0, (nx - 1) * cell, 0.0, (ny - 1) * cell) if dims == 3 else (0.0, (nx - 1) * cell)
    soil = Carpet(preset, extent=ext, cell=cell, dims=dims, dtype=dtype)
    m = soil.model
    assert (m.ny, m.nx) == ((ny if dims == 3 else 1), nx), (m.ny, m.nx)
    rng = np.random.default_rng(0)
    # a random load field so that anchors and links are busy (some yielding)
    soil.f_ext[2] = -rng.uniform(0, 3e4, size=(m.ny, m.nx)) * m.cell_area
    h = 0.9 * soil.dt_stable
    for _ in range(20):
        soil._substep(h)
    step = _median_time(lambda: soil._substep(h), repeat)
    snap = soil.snapshot()
    copy = _median_time(lambda: snap.copy_into(soil.state), repeat)
    n = m.n_masses
    return dict(shape=f"{nx}x{ny}" if dims == 3 else f"{nx} (2D)", masses=n,
                step_ns=step / n * 1e9, copy_ns=copy / n * 1e9, ratio=step / copy,
                state_MB=soil.state.nbytes() / 1e6)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip 1024x1024")
    ap.add_argument("--preset", default="lete_sand")
    a = ap.parse_args(argv)
    cases = [((200, 1), 2), ((28, 28), 3), ((256, 256), 3)]
    if not a.quick:
        cases.append(((1024, 1024), 3))
    print(f"carpet step, serial (one thread), preset {a.preset}")
    print(f"{'grid':>14} {'dtype':>8} {'masses':>9} {'state MB':>9} {'step ns/mass':>13} "
          f"{'copy ns/mass':>13} {'step/copy':>10}")
    for shape, dims in cases:
        for dt in (np.float64, np.float32):
            r = bench(shape, dims, a.preset, repeat=5 if shape[0] >= 1024 else 50, dtype=dt)
            print(f"{r['shape']:>14} {np.dtype(dt).name:>8} {r['masses']:>9d} {r['state_MB']:>9.1f} "
                  f"{r['step_ns']:>13.2f} {r['copy_ns']:>13.2f} {r['ratio']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
