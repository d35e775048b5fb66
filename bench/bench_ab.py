"""Same-run A/B of a bit-identical speed-up: this tree's soil against an
earlier commit's, driven in lockstep (not a test: a timing is a benchmark).

A change that keeps every bit leaves both soils on the same trajectory, so
their costs can be compared block by block: each case (the commit's soil,
this tree's, MuJoCo's rigid plane) runs ``--block`` physics steps in turn,
the order alternating, and this thread's CPU time per block is kept. On a
shared machine the load changes from second to second; adjacent blocks of
the same state see nearly the same load, so the median of the paired
ratios (this tree / the commit) is steadier than ratios of whole runs. The
two soils' states (qpos, qvel and every carpet field) are compared at the
end: ``identical False`` means the change is not bit-identical and the
timing pairs are no longer like for like.

The commit's package is extracted with ``git archive`` into a temporary
folder as ``mjsoil_base`` (its lazy imports renamed) and compiled into its
own numba cache folder (the first run compiles both: minutes).

    python bench/bench_ab.py --base 1683a28 [--cases car03,car035,rover4]
                             [--seconds 6] [--block 50] [--every 1]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)


def extract(commit, root):
    """The commit's ``mjsoil`` as package ``mjsoil_base`` under ``root``."""
    dst = os.path.join(root, "mjsoil_base")
    if not os.path.isdir(dst):
        os.makedirs(root, exist_ok=True)
        tar = subprocess.run(["git", "-C", os.path.join(HERE, ".."), "archive", commit, "mjsoil"],
                             check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", root], input=tar, check=True)
        os.rename(os.path.join(root, "mjsoil"), dst)
        init = os.path.join(dst, "__init__.py")
        with open(init) as f:
            s = f.read()
        with open(init, "w") as f:
            f.write(s.replace('"mjsoil.', '"mjsoil_base.'))
    sys.path.insert(0, root)


def _scene(case, attach):
    import bench_car as bc
    from mjsoil.vehicles import rovers
    if case == "rover4":       # as bench/bench_rover.py: 6 m x 3 m of soil at 2 cm
        m = rovers.load_model("rover4", floor=attach is None)
        d = mujoco.MjData(m)
        soil = None if attach is None else attach(m, d, preset="dry_sand", cell=0.02,
                                                  extent=(-0.8, 5.2, -1.5, 1.5))
        return m, d, soil
    m = mujoco.MjModel.from_xml_string(bc.car_xml(*bc.CARS[case]))
    d = mujoco.MjData(m)
    soil = None if attach is None else attach(
        m, d, preset="dry_sand", cell=0.02, extent=(-1.0 - 0.5 * bc.CARS[case][2], 15.0, -2.0, 2.0))
    return m, d, soil


def lockstep(case, attach_old, attach_new, seconds, block, every, throttle=0.6):
    runs = {"old": _scene(case, attach_old), "new": _scene(case, attach_new),
            "rigid": _scene(case, None)}
    for att in (attach_old, attach_new):         # compile or load, outside the timing
        _, d, s = _scene(case, att)
        d.ctrl[:] = throttle
        s.step(2)
    order = ["old", "new", "rigid"]
    t = {k: [] for k in order}
    for b in range(int(round(seconds / 0.002)) // block):
        for k in (order if b % 2 == 0 else order[::-1]):
            m, d, s = runs[k]
            c = time.thread_time()
            for _ in range(block // every):
                d.ctrl[:] = throttle
                if s is None:
                    mujoco.mj_step(m, d, every)
                else:
                    s.step(every)
            t[k].append((time.thread_time() - c) / block)
    a = {k: np.array(v) for k, v in t.items()}
    (_, d0, s0), (_, d1, s1) = runs["old"], runs["new"]
    st0, st1 = s0.carpet.state, s1.carpet.state
    same = bool((d0.qpos == d1.qpos).all() and (d0.qvel == d1.qvel).all()
                and all((getattr(st0, f) == getattr(st1, f)).all() for f in st0.FIELDS))
    return a, same


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against")
    ap.add_argument("--cases", default="car03,car035,rover4")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--block", type=int, default=50)
    ap.add_argument("--every", type=int, default=1, help="controller period [physics steps]")
    a = ap.parse_args(argv)
    root = os.path.join(tempfile.gettempdir(), f"mjsoil_ab_{a.base}")
    extract(a.base, root)
    from mjsoil.cosim.coupler import attach as attach_new
    from mjsoil_base.cosim.coupler import attach as attach_old
    print(f"this tree against {a.base}, dry sand, 2 cm; blocks of {a.block} steps, controller "
          f"every {a.every} step(s), {a.seconds:g} s; thread CPU per physics step")
    for case in a.cases.split(","):
        t, same = lockstep(case, attach_old, attach_new, a.seconds, a.block, a.every)
        r = t["new"] / t["old"]
        med = {k: float(np.median(v)) for k, v in t.items()}
        print(f"   {case}: {a.base} {1e6 * med['old']:.1f} us, this tree {1e6 * med['new']:.1f}, "
              f"rigid {1e6 * med['rigid']:.1f} (medians); paired this/{a.base} median "
              f"{np.median(r):.3f} (quartiles {np.quantile(r, 0.25):.3f}-{np.quantile(r, 0.75):.3f}), "
              f"totals {t['new'].sum() / t['old'].sum():.3f}; soil/rigid {med['old'] / med['rigid']:.2f}"
              f" -> {med['new'] / med['rigid']:.2f}; identical {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
