"""Terrain size against cost: dense and tiled storage (issue #12.3; not a
test: a timing is a benchmark, DESIGN §7).

The same car (rover4, full throttle straight on, 2 ms step, dry sand at
2 cm cells) on square terrains of 10 m, 80 m and 1 km (``attach``'s
storage ``auto``: dense, tiled, tiled), all three alive in one process:

1. attach time [s] (wall) and the storage chosen;
2. the 1 km drive: ``--distance`` metres (default 1000) in pieces of
   ``--piece`` physics steps, each piece of the 1 km terrain followed by
   one of the 10 m terrain (and every other one by one of the 80 m): the
   cost per step of each is the thread CPU time of ``soil.step`` (MuJoCo,
   the soil, the energy checks and the window's shifts: all of it) over the
   piece. The 10 m and 80 m rovers drive their terrain from a reset and 1 s
   of warm-up (untimed), and start again near its end. The machine is
   shared and its load drifts: the pieces interleaved, a piece of the 1 km
   drive is compared with the 10 m pieces timed around it;
   Over its first ``--same`` - 7 m the 1 km drive is also run in step with the same
   drive on a dense terrain ``--same`` m long (default
   120 m), 2 m wide (a piece of each in turn, the same
   place on the same drive: the rover's state changes along a drive, its
   active domains ~1/3 larger past x ~ 20 m, which a 10 m terrain never
   reaches): what the tiled storage itself costs;
3. per ``--segment`` metres of the drive (default 50): the median cost per
   step of its 1 km pieces and of the dense, 10 m and 80 m pieces timed among
   them, their ratios, the shifts and their share: a trend with distance
   shows;
4. over the whole drive: the median and spread (quartiles, extremes) of the
   segments' ratios and of the pieces' pairwise ratios (1 km piece over the
   10 m piece timed right after it);
5. memory of the store per touched node [B] (every tile saved, its real
   bytes: buffers and Python objects), and the dense grid's per node.

``--dense`` also attaches the 80 m terrain dense (2.8 GB, several seconds).

    python bench/bench_terrain_size.py [--quick] [--distance 1000] [--segment 50] [--piece 2000]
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
CTL = controllers.ConstantDrive(1.0)


class Scene:
    """rover4 on a square terrain of ``side`` [m] from x = -1 m."""

    def __init__(self, side, storage="auto", width=None):
        self.side = side
        self.m = rovers.load_model("rover4")
        self.d = mujoco.MjData(self.m)
        w = side if width is None else width
        t0 = time.perf_counter()
        self.soil = attach(self.m, self.d, preset="dry_sand", cell=CELL, storage=storage,
                           extent=(-1.0, side - 1.0, -w / 2, w / 2))
        self.attach_s = time.perf_counter() - t0
        self.pieces = []            # us per step of each timed piece
        self.area = []              # mean active-domain nodes per step of each piece

    def steps(self, n, timed=True):
        """``n`` physics steps (10 per controller call); thread CPU time [s]."""
        m, d, soil = self.m, self.d, self.soil
        cpu = 0.0
        area = 0
        for _ in range(n // 10):
            d.ctrl[:] = CTL(d.time, m, d)
            t0 = time.thread_time()
            soil.step(10)
            cpu += time.thread_time() - t0
            r = soil.rects[:soil.nrect]
            area += int(((r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2])).sum())
        self._area = area / max(n // 10, 1)
        return cpu

    def restart_if_near_end(self, room):
        """Back to the start (reset, 1 s warm-up untimed) when fewer than
        ``room`` [m] of the terrain are left ahead."""
        if self.d.qpos[0] > self.side - 1.0 - room or self.d.time == 0.0:
            mujoco.mj_resetData(self.m, self.d)
            self.soil.reset()
            self.steps(int(round(1.0 / self.m.opt.timestep)), timed=False)

    def piece(self, n):
        us = self.steps(n) / n * 1e6
        self.pieces.append(us)
        self.area.append(self._area)
        return us


def q(a):
    """(median, lower quartile, upper quartile, min, max) of ``a``."""
    a = np.asarray(a, float)
    return (float(np.median(a)), float(np.percentile(a, 25)), float(np.percentile(a, 75)),
            float(a.min()), float(a.max()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="a 100 m drive in 25 m segments")
    ap.add_argument("--distance", type=float, default=1000.0, help="the 1 km drive's length [m]")
    ap.add_argument("--segment", type=float, default=50.0, help="[m] per reported segment")
    ap.add_argument("--piece", type=int, default=2000, help="physics steps per timed piece")
    ap.add_argument("--dense", action="store_true", help="also attach the 80 m terrain dense")
    ap.add_argument("--same", type=float, default=120.0,
                    help="[m] length of the dense terrain (2 m wide) driven in step with the 1 km")
    a = ap.parse_args()
    if a.quick:
        a.distance, a.segment = 100.0, 25.0
    # warm-up: compile or load every kernel outside the timings
    w = Scene(4.0, "dense")
    w.steps(200)
    w = Scene(30.0, "tiled")
    w.steps(1250)
    w.soil.shift_window(0, 1)           # (the shift's own kernels)
    w.steps(200)
    del w
    print(f"rover4, full throttle, dry sand, cell {CELL} m; thread CPU time of soil.step, "
          f"pieces of {a.piece} steps interleaved")
    sc = {side: Scene(side) for side in (10.0, 80.0, 1000.0)}
    print(f"{'terrain':>9} {'storage':>8} {'grid':>15} {'window':>11} {'attach s':>9}")
    for side, s in sc.items():
        t = s.soil.tiles
        g = s.soil.report["grid"]
        win = f"{t.shape[0]}x{t.shape[1]}" if t is not None else "-"
        print(f"{side:>8.0f}m {s.soil.report['storage']:>8} {g[0]:>7}x{g[1]:<7} {win:>11} "
              f"{s.attach_s:>9.3f}")
    if a.dense:
        s80 = Scene(80.0, "dense")
        print(f"{80:>8.0f}m {'dense':>8} {s80.soil.report['grid'][0]:>7}x"
              f"{s80.soil.report['grid'][1]:<7} {'-':>11} {s80.attach_s:>9.3f}")
        del s80
    ref, mid, big = sc[10.0], sc[80.0], sc[1000.0]
    # the same drive on a dense terrain 2 m wide, in step with the 1 km one
    # over its first 35 m: the same rover state at the same place (the
    # rover's state changes along a drive: its domains grow ~1/3 past
    # x ~ 20 m, which no 10 m terrain reaches)
    same = Scene(a.same, "dense", width=2.0)
    print(f"{a.same:>4.0f}m x 2m {same.soil.report['storage']:>8} {same.soil.report['grid'][0]:>7}x"
          f"{same.soil.report['grid'][1]:<7} {'-':>11} {same.attach_s:>9.3f}")
    pair_same = []
    room = 1.5 * a.piece * big.m.opt.timestep + 0.5     # [m] a piece needs ahead (< 1.5 m/s)
    for s in (ref, mid):
        s.restart_if_near_end(room)
    big.steps(int(round(1.0 / big.m.opt.timestep)), timed=False)
    same.steps(int(round(1.0 / big.m.opt.timestep)), timed=False)
    t = big.soil.tiles
    x0 = float(big.d.qpos[0])
    nseg = int(np.ceil(a.distance / a.segment))
    print(f"\nthe drive on the 1 km terrain: {a.distance:.0f} m from x = {x0:.2f} m, per "
          f"{a.segment:.0f} m: median us/step of its pieces, of the 10 m and 80 m pieces "
          f"among them")
    print(f"{'x from m':>9} {'to m':>7} {'pieces':>6} {'1 km':>7} {'dense':>7} {'10 m':>7} "
          f"{'80 m':>7} {'1km/d':>7} {'1km/10m':>7} {'80m/10m':>7} {'shifts':>6} "
          f"{'shift us/step':>13} {'records':>7} {'domain nodes 1km/dense/10m':>26}")
    seg_ratio, pair_ratio, seg_rows = [], [], []
    n_all = 0
    cpu_all = 0.0
    t_wall = time.perf_counter()
    k_piece = 0
    for k in range(nseg):
        goal = x0 + a.segment * (k + 1)
        b0, r0, m0, q0 = len(big.pieces), len(ref.pieces), len(mid.pieces), len(same.pieces)
        s0, st0 = t.shifts, t.shift_time
        xa = float(big.d.qpos[0])
        while big.d.qpos[0] < goal:
            us = big.piece(a.piece)
            n_all += a.piece
            cpu_all += us * a.piece * 1e-6
            if same.d.qpos[0] < same.side - 1.0 - room:
                pair_same.append(us / same.piece(a.piece))
            ref.restart_if_near_end(room)
            pair_ratio.append(us / ref.piece(a.piece))
            if k_piece % 2 == 0:
                mid.restart_if_near_end(room)
                mid.piece(a.piece)
            k_piece += 1
            if big.d.time > 4 * a.distance + 100:
                raise RuntimeError(f"the rover stalled at x = {big.d.qpos[0]:.2f} m")
        bm = float(np.median(big.pieces[b0:]))
        rm = float(np.median(ref.pieces[r0:]))
        mm = float(np.median(mid.pieces[m0:])) if len(mid.pieces) > m0 else float("nan")
        qm = float(np.median(same.pieces[q0:])) if len(same.pieces) > q0 else float("nan")
        nb = (len(big.pieces) - b0) * a.piece
        seg_ratio.append(bm / rm)
        seg_rows.append(bm)
        print(f"{xa:>9.1f} {float(big.d.qpos[0]):>7.1f} {len(big.pieces) - b0:>6} {bm:>7.1f} "
              f"{qm:>7.1f} {rm:>7.1f} {mm:>7.1f} {bm / qm:>7.2f} {bm / rm:>7.2f} {mm / rm:>7.2f} "
              f"{t.shifts - s0:>6} "
              f"{(t.shift_time - st0) / nb * 1e6:>13.2f} {len(t.records):>7} "
              f"{np.mean(big.area[b0:]):>8.0f}/{np.mean(same.area[q0:]) if len(same.area) > q0 else float('nan'):>6.0f}/"
              f"{np.mean(ref.area[r0:]):>6.0f}", flush=True)
    wall = time.perf_counter() - t_wall
    print(f"drive: {n_all} steps ({n_all * big.m.opt.timestep:.0f} s simulated, {wall:.0f} s "
          f"wall with the 10 m and 80 m pieces), rover at x = {big.d.qpos[0]:.1f} m, "
          f"y = {big.d.qpos[1]:.2f} m; {t.shifts} shifts (one per {n_all / max(t.shifts, 1):.0f} "
          f"steps), {t.shift_time / n_all * 1e6:.2f} us/step: "
          + ", ".join(f"{kk} {v / max(t.shifts, 1) * 1e3:.2f}" for kk, v in t.shift_parts.items())
          + " ms CPU per shift")
    print(f"\ncost per step [us], median (quartiles; extremes) over the pieces:")
    for name, s in (("10 m", ref), ("80 m", mid), ("1 km", big), ("dense", same)):
        m_, lo, hi, mn, mx = q(s.pieces)
        print(f"  {name:>10}: {m_:6.1f} ({lo:.1f}-{hi:.1f}; {mn:.1f}-{mx:.1f}), {len(s.pieces)} "
              f"pieces; active domains {np.mean(s.area):.0f} nodes per step on average")
    if pair_same:
        m_, lo, hi, mn, mx = q(pair_same)
        print(f"1 km tiled / {a.same:.0f} m dense, the same drive in step (x < {same.side - 1.0 - room:.0f} m)"
              f", piece by piece: median {m_:.3f} (quartiles {lo:.3f}-{hi:.3f}; extremes "
              f"{mn:.3f}-{mx:.3f}) over {len(pair_same)} pairs")
    m_, lo, hi, mn, mx = q(seg_ratio)
    print(f"1 km / 10 m per {a.segment:.0f} m segment: median {m_:.3f} (quartiles {lo:.3f}-"
          f"{hi:.3f}; extremes {mn:.3f}-{mx:.3f}) over {len(seg_ratio)} segments")
    m_, lo, hi, mn, mx = q(pair_ratio)
    print(f"1 km / 10 m piece by piece: median {m_:.3f} (quartiles {lo:.3f}-{hi:.3f}; extremes "
          f"{mn:.3f}-{mx:.3f}) over {len(pair_ratio)} pairs")
    half = len(seg_rows) // 2
    if half:
        print(f"trend: the drive's second half / its first half (1 km pieces): "
              f"{np.median(big.pieces[len(big.pieces) // 2:]) / np.median(big.pieces[:len(big.pieces) // 2]):.3f}; "
              f"segment ratios, last {half} / first {half}: "
              f"{np.median(seg_ratio[-half:]) / np.median(seg_ratio[:half]):.3f}")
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
