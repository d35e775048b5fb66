"""Scripted baselines for the LooseSoilRover-v0 tasks, scored exactly as a
policy is (same env, seeds, reward and metrics; the controller runs at the
physics rate through ``env.unwrapped.set_scripted_controller``).

    python train/baselines.py --task traverse --episodes 20 --out runs/baselines

=========  ==================================================================
task       baselines (:mod:`mjsoil.vehicles.controllers`)
=========  ==================================================================
traverse   ``constant_drive`` (throttle 1), ``constant_drive_half`` (0.5)
climb      ``peristaltic`` (inch-worm gait, front lift 0.5, wheel assist 0.3),
           ``peristaltic_pure`` (the gait alone), ``wheels_only`` (throttle 1)
climb_soft the same three as climb
dune       ``full_throttle`` (constant 1: the best constant throttle of the
           study ``studies/rover4_slope.toml``), ``half_throttle`` (0.5),
           ``slip_control`` (traction control, :class:`SlipControl` defaults)
=========  ==================================================================

Writes ``<out>/<task>/<baseline>/metrics.json`` and a summary
``<out>/<task>/baselines.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import _common as C  # noqa: E402


def baselines(task: str) -> dict:
    """name -> factory of a fresh controller, for ``task``."""
    from mjsoil.vehicles import controllers as ctl
    table = {
        "traverse": {
            "constant_drive": lambda: ctl.ConstantDrive(throttle=1.0),
            "constant_drive_half": lambda: ctl.ConstantDrive(throttle=0.5),
        },
        "climb": {
            "peristaltic": lambda: ctl.PeristalticGait(lift=0.5, assist=0.3),
            "peristaltic_pure": lambda: ctl.PeristalticGait(),
            "wheels_only": lambda: ctl.WheelsOnly(throttle=1.0),
        },
        "climb_soft": {
            "peristaltic": lambda: ctl.PeristalticGait(lift=0.5, assist=0.3),
            "peristaltic_pure": lambda: ctl.PeristalticGait(),
            "wheels_only": lambda: ctl.WheelsOnly(throttle=1.0),
        },
        "dune": {
            "full_throttle": lambda: ctl.ConstantDrive(throttle=1.0),
            "half_throttle": lambda: ctl.ConstantDrive(throttle=0.5),
            "slip_control": lambda: ctl.SlipControl(),
        },
    }
    if task not in table:
        raise ValueError(f"unknown task {task!r}; valid: {', '.join(table)}")
    return table[task]


def evaluate_baseline(task, name, episodes=20, seed=1000, env_kwargs=None, video=None,
                      size=(480, 360)) -> dict:
    import gymnasium as gym
    import mjsoil  # noqa: F401
    make = baselines(task)
    if name not in make:
        raise ValueError(f"unknown baseline {name!r} for task {task!r}; valid: {', '.join(make)}")
    kw = dict(env_kwargs or {}, task=task)
    eps = []
    for k in range(episodes):
        rec = video is not None and k == 0
        env = gym.make(C.ENV_ID, **kw, **(dict(render_mode="rgb_array", width=size[0],
                                                height=size[1]) if rec else {}))
        frames = [] if rec else None
        eps.append(C.run_episode(env, None, seed + k, frames=frames, scripted=make[name]()))
        if rec:
            C.write_video(video, frames, env.metadata["render_fps"])
        env.close()
        e = eps[-1]
        print(f"{task}/{name} seed {e['seed']}: distance {e['distance_m']:.2f} m, "
              f"{e['termination']}, return {e['episode_return']:.1f}", flush=True)
    return dict(task=task, baseline=name, env_kwargs=kw, summary=C.summarise(eps), episodes=eps)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="traverse")
    p.add_argument("--baseline", default=None, help="one baseline (default: all of the task's)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--env-kwargs", default="{}")
    p.add_argument("--out", default="runs/baselines")
    p.add_argument("--video", action="store_true", help="video of each baseline's first episode")
    args = p.parse_args(argv)
    names = [args.baseline] if args.baseline else list(baselines(args.task))
    out = pathlib.Path(args.out) / args.task
    summary = {}
    for n in names:
        res = evaluate_baseline(args.task, n, args.episodes, args.seed, json.loads(args.env_kwargs),
                                video=out / n / "video.mp4" if args.video else None)
        C.write_json(out / n / "metrics.json", res)
        summary[n] = res["summary"]
    C.write_json(out / "baselines.json", summary)
    print(json.dumps(C.json_safe(summary), indent=2))
    return summary


if __name__ == "__main__":
    main()
