"""Active-domain settings A against B on the same vehicles in the same run:
cost per physics step and what it changes (not a test: a timing is a
benchmark, DESIGN §7; issue #12 item 4).

Each setting is a margin ``margin_cells`` (an int, or ``(fewest, most)``)
and the border speed ``WAKE_SPEED`` [m/s] above which a side of a domain
grows (see ``mjsoil.cosim.coupler._domains``), written ``MARGIN@SPEED``,
e.g. ``"(2,8)@0.005"`` (the defaults before this bench; A by default, B
``"(2,8)@0.02"``, the defaults since) or ``"1"`` (a fixed
margin of 1 cell at the default speed).

For each vehicle (car03 and car045 of bench/bench_car.py, rover4 of
bench/bench_rover.py, all at throttle 0.6 on ``--preset``, 2 cm cells) three
copies run side by side, interleaved in blocks of ``--block`` physics steps
(``soil.step(block)`` / ``mj_step(m, d, block)``): the soil under setting A,
the soil under B, and the rigid plane. Each block's cost is this thread's
CPU time (``time.thread_time``: on a shared machine the wall time measures
the others' load), so A and B see the same machine state within a block
pair; printed: the 25th percentile of each [µs per physics step] (the
first quarter of the drive, the car speeding up, left out), the median of
the block-by-block ratio B/A, soil/rigid for each, the masses integrated per
step (mean) and in contact, and the results: distance driven [m] and the
deepest sinkage in the soil [mm] after the drive, for A and B.

    python bench/bench_domains.py [--a "(2,8)@0.005"] [--b "(2,8)@0.02"] [--seconds 4]
                                  [--vehicles car03,car045,rover4] [--block 25]
"""
from __future__ import annotations

import argparse
import ast
import os
import sys
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
import bench_car as bc  # noqa: E402
from mjsoil.cosim import coupler as cp  # noqa: E402
from mjsoil.vehicles import rovers  # noqa: E402


def _setting(text):
    """``"MARGIN@SPEED"`` -> (margin_cells, wake speed [m/s])."""
    margin, _, speed = text.partition("@")
    return ast.literal_eval(margin), float(speed) if speed else cp.WAKE_SPEED


def _scene(vehicle, soil_on, preset, setting=None):
    if vehicle == "rover4":
        m = rovers.load_model("rover4", floor=not soil_on)
        extent = (-0.8, 5.2, -1.5, 1.5)
    else:
        m = mujoco.MjModel.from_xml_string(bc.car_xml(*bc.CARS[vehicle]))
        extent = (-1.0 - 0.5 * bc.CARS[vehicle][2], 15.0, -2.0, 2.0)
    d = mujoco.MjData(m)
    if not soil_on:
        return m, d, None
    margin, speed = setting
    wake = cp.WAKE_SPEED
    cp.WAKE_SPEED = speed                     # read when the coupling is built
    try:
        soil = cp.attach(m, d, preset=preset, cell=0.02, extent=extent, margin_cells=margin)
    finally:
        cp.WAKE_SPEED = wake
    return m, d, soil


def ab(vehicle, preset, a, b, seconds, block, throttle=0.6):
    runs = [_scene(vehicle, True, preset, a), _scene(vehicle, True, preset, b),
            _scene(vehicle, False, preset)]
    n = int(round(seconds / runs[0][0].opt.timestep)) // block
    cost = np.zeros((3, n))
    integrated = np.zeros((2, n))
    contact = np.zeros((2, n))
    for k in range(n):
        for r, (m, d, soil) in enumerate(runs):
            d.ctrl[:] = throttle
            c0 = time.thread_time()
            if soil is None:
                mujoco.mj_step(m, d, block)
            else:
                soil.step(block)
            cost[r, k] = (time.thread_time() - c0) / block
            if soil is not None:
                rect = soil.rects[:soil.nrect]
                integrated[r, k] = ((rect[:, 1] - rect[:, 0]) * (rect[:, 3] - rect[:, 2])).sum()
                contact[r, k] = (soil.cgeom >= 0).sum()
    k0 = n // 4
    p25 = np.percentile(cost[:, k0:], 25, axis=1) * 1e6
    ratio = float(np.median(cost[1, k0:] / cost[0, k0:]))
    out = dict(p25=p25, ratio=ratio, integrated=integrated[:, k0:].mean(axis=1),
               contact=contact[:, k0:].mean(axis=1))
    for r in range(2):
        m, d, soil = runs[r]
        out[f"dist{r}"] = float(d.qpos[0])
        out[f"sink{r}"] = -1e3 * float(soil.carpet.state.u[2, -1].min())
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", default="(2,8)@0.005", help="setting A: MARGIN@SPEED")
    ap.add_argument("--b", default="(2,8)@0.02", help="setting B: MARGIN@SPEED")
    ap.add_argument("--preset", default="dry_sand")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--block", type=int, default=25, help="physics steps per timed block")
    ap.add_argument("--vehicles", default="car03,car045,rover4")
    args = ap.parse_args(argv)
    a, b = _setting(args.a), _setting(args.b)
    print(f"A = margin {a[0]} @ {a[1]} m/s, B = margin {b[0]} @ {b[1]} m/s; {args.preset}, "
          f"2 cm, {args.seconds} s at throttle 0.6, blocks of {args.block} steps, thread CPU")
    print("   vehicle   A us/step  B us/step  rigid  B/A    soil/rigid A  B   integrated A  B"
          "   contact   distance A  B [m]      sinkage A  B [mm]")
    for v in args.vehicles.split(","):
        o = ab(v, args.preset, a, b, args.seconds, args.block)
        p = o["p25"]
        print(f"   {v:8s} {p[0]:9.1f} {p[1]:9.1f} {p[2]:7.1f} {o['ratio']:6.3f} "
              f"{p[0] / p[2]:9.2f} {p[1] / p[2]:5.2f} {o['integrated'][0]:9.0f} "
              f"{o['integrated'][1]:5.0f} {o['contact'][0]:7.0f}   "
              f"{o['dist0']:.4f} {o['dist1']:.4f}   {o['sink0']:.2f} {o['sink1']:.2f}",
              flush=True)


if __name__ == "__main__":
    main()
