"""Agglomerate step cost per grain, beside the memory floor (not a test).

For a settled bed of the one-minimum agglomerate (preset ``agglomerate_2b``)
in 3D at over 30 000 grains (issue #13's target: at most 60 ns per
grain-step on one core; LAMMPS' GRANULAR package, Hooke with history, 33 600
grains, ran at 89 ns on this machine), in 2D, and of the cohesionless
``sand``: time per grain per substep of :meth:`Agglomerate.step`
(neighbour-list rebuilds included), the pairs per grain (listed, in reach of
the law, in compression), the time to copy the state arrays (positions and
velocities) once — the memory floor, a step must at least read and write
them — and their ratio, all measured in the same run: the best (and the
median) of many short steps, timed in turn with the parts below. Times are the CPU time of this thread
(``time.thread_time``), so that other processes on a shared machine do not
count; on a busy machine they still slow it (caches), so compare figures of
one run.

For the 3D agglomerate the parts are timed alone, interleaved with the steps: the pair
forces through the general kernel (:func:`~mjsoil.grains._kernel.pair_forces`)
and through the vectorised one-law kernel that the step uses for it
(:func:`~mjsoil.grains._kernel.pair_forces_one_law`, the same bits), the
walls, and one neighbour-list rebuild.

Then the cost of a coupled physics step (``mjsoil.attach(kind="grains")``,
a cylinder wheel rolling on a 3D sand bed): the whole
:meth:`GrainCoupling.step`, and its parts measured alone in the same run
(the one contact kernel for all geoms and grains, the grains' own step,
MuJoCo's step), per step and per grain.

    python bench/bench_grains.py [--quick]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.grains import Agglomerate  # noqa: E402
from mjsoil.grains import _kernel as K  # noqa: E402
from mjsoil.grains.presets import get  # noqa: E402


def _best(f, reps):
    best = math.inf
    for _ in range(reps):
        t = time.thread_time()
        f()
        best = min(best, time.thread_time() - t)
    return best


def _interleaved(fns, reps):
    """Best and median CPU time [s] of each of ``fns`` (a dict), timed in
    turn ``reps`` times, so that the load of a shared machine falls alike on
    all of them (their ratios are then of the same moments)."""
    t = {k: [] for k in fns}
    for _ in range(reps):
        for k, f in fns.items():
            t0 = time.thread_time()
            f()
            t[k].append(time.thread_time() - t0)
    return {k: (min(v), float(np.median(v))) for k, v in t.items()}


def bench(preset, dims, width, depth, reps, dt, parts=False):
    """Time per grain-step of a settled bed: ``reps`` steps of ``dt`` [s]
    (each ``sub`` substeps, rebuilds of the neighbour list included), best
    and median; with ``parts``, the pair forces (general and one-law
    kernels), the walls and one rebuild timed alone, interleaved with the
    steps."""
    kinds, fr = get(preset)
    ext = (0.0, width) if dims == 2 else (0.0, width, 0.0, width)
    ag = Agglomerate.bed(kinds, fractions=fr, dims=dims, extent=ext, depth=depth, seed=0)
    ag.settle(0.1)
    sub = int(math.ceil(dt / (0.9 * ag.dt_stable)))
    ag.step(dt)                                   # compiled and warm
    rebuilds = [0]
    rebuild = ag.rebuild

    def counted():
        rebuilds[0] += 1
        rebuild()
    ag.rebuild = counted
    fns = {"step": lambda: ag.step(dt)}
    if parts:
        f, s3 = np.zeros_like(ag.pos), np.zeros(3)
        hist = np.zeros_like(ag._hist)
        a = (ag.pos, ag.vel)
        fns["general"] = lambda: K.pair_forces(*a, ag.typ, ag._pairs, ag._npairs, ag.ptab,
                                               ag.law, ag.prof_d, ag.prof_f, ag.kcol, ag.zn,
                                               ag.mu, ag.gt, ag.kt, hist, 1e-5, f, s3, s3, s3)
        fns["one-law"] = lambda: K.pair_forces_one_law(*a, ag._pairs, ag._npairs, ag.law,
                                                       ag.prof_d, ag.prof_f, ag.kcol, ag.zn,
                                                       ag.mu, ag.gt, ag._buf, f)
        fns["walls"] = lambda: K.wall_forces(*a, ag.rad, ag.typ, ag.lo, ag.hi, ag.kw, ag.zw,
                                             ag.muw, ag.gtw, ag.ktw, ag._whist, 1e-5, f,
                                             np.zeros(dims), ag._wall_idx, ag._n_wall)
    t = _interleaved(fns, reps)
    steps = (reps + 1) * sub
    del ag.rebuild
    pos, vel = ag.pos, ag.vel
    p2, v2 = pos.copy(), vel.copy()

    def copy():
        np.copyto(p2, pos)
        np.copyto(v2, vel)
    t["copy"] = (_best(copy, 50), 0.0)
    if parts:
        t["rebuild"] = (_best(ag.rebuild, 5), 0.0)
    g = 1e9 / ag.n
    ns, med = t["step"][0] / sub * g, t["step"][1] / sub * g
    ns_copy = t["copy"][0] * g
    p = ag._pairs[:ag._npairs]
    d = np.linalg.norm(ag.pos[p[:, 1]] - ag.pos[p[:, 0]], axis=1)
    q = ag.ptab[ag.typ[p[:, 0]], ag.typ[p[:, 1]]]
    live = d < ag.prof_d[q, -1]
    touch = d < ag.rad[p[:, 0]] + ag.rad[p[:, 1]]
    print(f"{preset:15s} {dims}D {ag.n:6d} grains  pairs/grain {len(p) / ag.n:4.2f} listed, "
          f"{live.sum() / ag.n:4.2f} in reach, {touch.sum() / ag.n:4.2f} compressed  "
          f"h = {ag.dt_stable * 0.9:.3g} s  step {ns:6.1f} ns/grain (median {med:6.1f})  "
          f"copy {ns_copy:5.2f} ns/grain  ratio {ns / ns_copy:4.0f}  "
          f"({rebuilds[0]} rebuilds in {steps} steps)")
    if not parts:
        return ns
    one, wall = t["one-law"][0] * g, t["walls"][0] * g
    print(f"  parts alone (best of {reps}, interleaved with the steps): pair forces "
          f"{t['general'][0] * g:6.1f} ns/grain (general kernel), {one:6.1f} (one-law kernel, "
          f"used by the step); walls {wall:5.1f} ({ag._n_wall} grains near one); "
          f"update and the rest {ns - one - wall:5.1f}; one rebuild {t['rebuild'][0] * g:5.0f} "
          f"ns/grain")
    return ns


WHEEL = """<mujoco><option timestep="{dt}" gravity="0 0 -9.81"/>
<worldbody><geom name="floor" type="plane" size="1 1 0.1"/>
<body name="wheel" pos="-0.02 0 0.03"><freejoint/>
<geom name="w" type="cylinder" size="0.02 0.01" euler="90 0 0" mass="0.05"/></body>
</worldbody></mujoco>"""


def bench_coupled(width, reps):
    import mujoco
    import mjsoil
    m = mujoco.MjModel.from_xml_string(WHEEL.format(dt=4.5e-5))
    d = mujoco.MjData(m)
    soil = mjsoil.attach(m, d, kind="grains", preset="sand", depth=0.02,
                         extent=(-width / 2, width / 2, -0.025, 0.025), dims=3)
    ag = soil.soil
    # set the wheel (radius 2 cm, axle along y) on the highest grains under it,
    # rolling forward at 0.1 m/s
    p, r = ag.pos, ag.rad
    dx = p[:, 0] - d.qpos[0]
    under = (np.abs(dx) < 0.02 + r) & (np.abs(p[:, 1]) < 0.01)
    d.qpos[2] = float((p[under, 2] + np.sqrt((0.02 + r[under]) ** 2 - dx[under] ** 2)).max())
    d.qvel[0], d.qvel[4] = 0.1, 0.1 / 0.02
    soil.step(400)                                 # compiled, in contact
    n = 200
    t_all = _best(lambda: soil.step(n), reps) / n
    t_contact = _best(lambda: [soil.contact_forces() for _ in range(n)], reps) / n
    snap = ag.snapshot()
    t_grains = _best(lambda: [ag.step(m.opt.timestep) for _ in range(n)], reps) / n
    ag.restore(snap)
    d2 = mujoco.MjData(m)
    d2.qpos[:], d2.qvel[:] = d.qpos, d.qvel
    t_mj = _best(lambda: [mujoco.mj_step(m, d2) for _ in range(n)], reps) / n
    us = 1e6
    print(f"coupled sand 3D {ag.n:6d} grains + wheel ({soil.contacts} in contact), "
          f"dt = {m.opt.timestep:.3g} s: step {t_all * us:7.1f} us "
          f"({t_all / ag.n * 1e9:6.1f} ns/grain) = contact kernel {t_contact * us:6.1f} us "
          f"({t_contact / t_all:4.0%}) + grains {t_grains * us:7.1f} us ({t_grains / t_all:4.0%}) "
          f"+ MuJoCo {t_mj * us:5.1f} us ({t_mj / t_all:4.0%}) + the rest; "
          f"{1.0 / (t_all / m.opt.timestep):.3g} x real time")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    reps = 12 if a.quick else 30
    print("serial numba, one core; step = one symplectic-Euler substep incl. rebuilds; "
          "CPU time of this thread, best of many interleaved samples")
    ns = bench("agglomerate_2b", 3, 0.24, 0.03, reps, 5e-4, parts=True)
    print(f"  target (issue #13): <= 60 ns/grain-step at >= 30 000 grains in 3D "
          f"(LAMMPS GRANULAR: 89 ns on this machine): {'met' if ns <= 60 else 'not met'}")
    bench("sand", 3, 0.12 if a.quick else 0.24, 0.03, reps, 5e-4)
    bench("agglomerate_2b", 2, 0.3, 0.05, reps, 2e-3)
    bench("sand", 2, 0.3, 0.05, reps, 2e-3)
    bench_coupled(0.07 if a.quick else 0.12, 3 if a.quick else 5)


if __name__ == "__main__":
    main()
