"""Env throughput: LooseSoilRover-v0 beside Gymnasium's Ant-v5, same run.

    python bench/bench_env.py [--steps 600] [--workers 2]

Measures env steps per second in one process and with ``--workers``
SubprocVecEnv workers (SB3, fork), for

* ``LooseSoilRover-v0`` (traverse: rover4 on dry sand, 20 Hz control, 20
  physics steps of 2.5 ms per env step), a fixed action (all wheels at 0.6,
  the rover rolling and rutting) and episodes reset as they end; and
* ``Ant-v5`` (frame_skip 5 of 10 ms: 20 Hz control too), random actions.

Prints a table, the real-time factor (wall seconds per simulated second,
< 1 is faster than real time), the per-phase split of the soil env's step
(``info["timings"]``) and the ratio of one soil-env step to one Ant-v5 step
(target: <= 3). ``--json PATH`` writes the numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _soil_env():
    import gymnasium as gym
    import mjsoil  # noqa: F401
    return gym.make("LooseSoilRover-v0")


def _ant_env():
    import gymnasium as gym
    return gym.make("Ant-v5")


def _action(env, rng):
    if env.spec.id.startswith("LooseSoilRover"):
        return np.full(env.action_space.shape, 0.6, np.float32)
    return rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)


def one_process(make, steps):
    env = make()
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(20):                            # warm up (JIT, caches)
        env.step(_action(env, rng))
    env.reset(seed=1)
    phases, resets, t_reset = {}, 0, 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(_action(env, rng))
        t = info.get("timings")
        if t is not None:
            for k, v in t.as_dict().items():
                phases[k] = phases.get(k, 0.0) + v
        if term or trunc:
            t1 = time.perf_counter()
            env.reset()
            t_reset += time.perf_counter() - t1
            resets += 1
    wall = time.perf_counter() - t0
    dt = env.unwrapped.dt
    physics = env.unwrapped.model.opt.timestep
    env.close()
    return dict(steps=steps, physics_dt_s=physics, frame_skip=int(round(dt / physics)), wall_s=wall, steps_per_s=steps / wall, step_ms=1e3 * wall / steps,
                control_dt_s=dt, real_time_factor=wall / (steps * dt), resets=resets,
                reset_s=t_reset, phases_ms={k: 1e3 * v / steps for k, v in phases.items()})


def workers(make, steps, n):
    from stable_baselines3.common.vec_env import SubprocVecEnv
    venv = SubprocVecEnv([make] * n, start_method="fork")
    venv.seed(0)
    venv.reset()
    probe = make()
    rng = np.random.default_rng(0)
    act = np.stack([_action(probe, rng) for _ in range(n)])
    dt = probe.unwrapped.dt
    probe.close()
    for _ in range(10):
        venv.step(act)
    k = max(1, steps // n)
    t0 = time.perf_counter()
    for _ in range(k):
        if make is _ant_env:
            act = rng.uniform(-1, 1, act.shape).astype(np.float32)
        venv.step(act)
    wall = time.perf_counter() - t0
    venv.close()
    total = k * n
    return dict(workers=n, steps=total, wall_s=wall, steps_per_s=total / wall,
                real_time_factor=wall / (total * dt))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=600, help="env steps per measurement")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    res = {}
    for name, make, steps in (("LooseSoilRover-v0", _soil_env, a.steps),
                              ("Ant-v5", _ant_env, a.steps * 10)):
        res[name] = dict(one=one_process(make, steps), vec=workers(make, steps, a.workers))
    s, ant = res["LooseSoilRover-v0"], res["Ant-v5"]
    ratio = s["one"]["step_ms"] / ant["one"]["step_ms"]
    res["ratio_soil_step_over_ant_step"] = ratio
    print(f"{'env':<20}{'1 process [steps/s]':>22}{'RTF':>8}{a.workers:>4} workers [steps/s]{'RTF':>8}")
    for name, r in res.items():
        if isinstance(r, dict):
            print(f"{name:<20}{r['one']['steps_per_s']:>22.1f}{r['one']['real_time_factor']:>8.3f}"
                  f"{r['vec']['steps_per_s']:>22.1f}{r['vec']['real_time_factor']:>8.3f}")
    ph = s["one"]["phases_ms"]
    print("soil env step [ms]: " + ", ".join(f"{k} {v:.2f}" for k, v in ph.items())
          + f"; {s['one']['frame_skip']} physics steps of {s['one']['physics_dt_s'] * 1e3:g} ms, "
          f"{ph.get('total', 0) / s['one']['frame_skip'] * 1e3:.0f} us each")
    print(f"one LooseSoilRover-v0 step = {ratio:.1f} x one Ant-v5 step (target <= 3)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)
    return res


if __name__ == "__main__":
    main()
