"""Evaluate a trained policy (or a scripted baseline) on seeded episodes of LooseSoilRover-v0.

    python train/evaluate.py --model runs/traverse_ppo/model.zip --episodes 20 --out runs/traverse_ppo/eval
    python train/evaluate.py --model runs/traverse_ppo/model.zip --episodes 20 --workers 2
    python train/evaluate.py --baseline full_throttle --task dune --episodes 20 --workers 2
    python train/evaluate.py --model M --episodes 200 --address auto      # on a Ray cluster

With ``--workers N`` (a local Ray with N CPUs) or ``--address`` (a Ray
cluster: ``auto`` or ``ray://HEAD:10001``) every episode is a Ray task,
started the way ``mjsoil study`` starts its runs
(:func:`mjsoil.tools.study.init_ray`); without them the episodes run one
after the other in this process. Both give the same numbers bit for bit
(an episode depends only on its seed). On a cluster the model's folder must
be readable at the same path on every node.

Loads the model (and ``vecnormalize.pkl`` beside it, if there is one, for
the observation statistics), reads the env's keyword arguments from the
run's ``config.json`` (override with ``--env-kwargs``), runs ``--episodes``
episodes with seeds ``--seed``, ``--seed + 1``, ... (deterministic actions
unless ``--stochastic``) and writes ``metrics.json`` (per episode and
summary: success rate, distance, slip, sinkage, energy, return), prints the
docs' metrics table row, and writes ``video.mp4`` of the first episode
(``--no-video`` to skip; with Ray, the first episode is run once more here
to film it). ``--baseline NAME --task TASK`` scores a scripted baseline of
``train/baselines.py`` the same way.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _common as C  # noqa: E402


def load_policy(model_path, algo=None):
    """(act(obs) -> action, run config) for a saved model."""
    import torch
    torch.set_num_threads(1)
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    model_path = pathlib.Path(model_path)
    if not model_path.is_file():
        raise ValueError(f"--model {model_path} does not exist")
    run_dir = model_path.parent
    cfg_path = run_dir / "config.json"
    cfg = json.loads(cfg_path.read_text()) if cfg_path.is_file() else {}
    algo = algo or cfg.get("algo", "ppo")
    Algo = dict(ppo=PPO, sac=SAC)[algo]
    model = Algo.load(str(model_path), device="cpu")
    vn_path = run_dir / "vecnormalize.pkl"
    norm = None
    if vn_path.is_file():
        import gymnasium as gym
        obs_space = model.observation_space
        act_space = model.action_space

        class _Spaces(gym.Env):
            observation_space, action_space = obs_space, act_space

            def reset(self, *, seed=None, options=None):
                return obs_space.sample(), {}

            def step(self, a):
                return obs_space.sample(), 0.0, False, False, {}

        norm = VecNormalize.load(str(vn_path), DummyVecEnv([_Spaces]))
        norm.training = False
        norm.norm_reward = False

    def act(obs, deterministic=True):
        o = norm.normalize_obs(obs[None]) if norm is not None else obs[None]
        a, _ = model.predict(o, deterministic=deterministic)
        return a[0]

    return act, cfg


_POLICIES: dict = {}


def _policy(model, algo):
    """load_policy, once per process (a Ray worker runs many episodes)."""
    key = (str(model), algo)
    if key not in _POLICIES:
        _POLICIES[key] = load_policy(model, algo)[0]
    return _POLICIES[key]


def episode(spec: dict, frames: list | None = None, render: tuple | None = None) -> dict:
    """One seeded episode described by ``spec`` (a plain dict, so that it
    travels to a Ray worker): ``seed``, ``env_kwargs`` and either ``model``
    (+ ``algo``, ``deterministic``) or ``baseline`` (+ ``task``). Returns
    :func:`_common.run_episode`'s metrics; ``frames`` (a list) collects the
    rendered frames at ``render`` = (width, height)."""
    import gymnasium as gym
    import mjsoil  # noqa: F401  (registers the env in a fresh worker)
    kw = dict(spec["env_kwargs"])
    if render is not None:
        kw.update(render_mode="rgb_array", width=render[0], height=render[1])
    scripted, act = None, None
    if spec.get("baseline"):
        from baselines import baselines
        kw["task"] = spec["task"]
        scripted = baselines(spec["task"])[spec["baseline"]]()
    else:
        pol = _policy(spec["model"], spec.get("algo"))
        det = bool(spec.get("deterministic", True))
        act = lambda o: pol(o, det)  # noqa: E731
    env = gym.make(C.ENV_ID, **kw)
    try:
        ep = C.run_episode(env, act, int(spec["seed"]), frames=frames, scripted=scripted)
        fps = env.metadata["render_fps"]
    finally:
        env.close()
    ep["render_fps"] = fps
    return ep


def run_episodes(specs: list[dict], workers: int | None = None, address: str | None = None,
                 progress: bool = True) -> list[dict]:
    """Every episode of ``specs``: as Ray tasks when ``workers`` or
    ``address`` is given (see :func:`mjsoil.tools.study.init_ray`), else one
    after the other here. Results in the order of ``specs``."""
    if workers is None and address is None:
        out = []
        for sp in specs:
            out.append(episode(sp))
            _print_episode(len(out) - 1, out[-1])
        return out
    from mjsoil.tools.study import init_ray
    ray = init_ray(address, workers, python_path=[pathlib.Path(__file__).resolve().parent])
    try:
        task = ray.remote(num_cpus=1)(episode)
        refs = [task.remote(sp) for sp in specs]
        index = {r: k for k, r in enumerate(refs)}
        done: dict[int, dict] = {}
        bar = None
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=len(refs), unit="episode", dynamic_ncols=True)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            k = index[ready[0]]
            done[k] = ray.get(ready[0])
            if bar is not None:
                bar.update()
                bar.set_postfix_str(f"last: {done[k]['termination']} {done[k]['distance_m']:.2f} m")
        if bar is not None:
            bar.close()
        return [done[k] for k in range(len(specs))]
    finally:
        if address is None:
            ray.shutdown()


def _print_episode(k, ep):
    print(f"episode {k} seed {ep['seed']}: return {ep['episode_return']:.1f}, "
          f"distance {ep['distance_m']:.2f} m, {ep['termination']}", flush=True)


TABLE_HEADER = ("| 20 seeded episodes | success | distance [m] | time [s] | mean slip | "
                "max sinkage [mm] | energy [J] | energy/m [J/m] | return |\n"
                "|---|---|---|---|---|---|---|---|---|")


def table_row(name: str, summary: dict) -> str:
    """The docs' metrics table row (docs/rl.md) of a :func:`_common.summarise`."""
    def m(k, scale=1.0, fmt="{:.2f}"):
        s = summary.get(k)
        return "-" if s is None else fmt.format(s["mean"] * scale)
    n = summary["episodes"]
    return (f"| {name} | {round(summary['success_rate'] * n)}/{n} | {m('distance_m')} | "
            f"{m('sim_s')} | {m('slip_mean', fmt='{:.3f}')} | {m('sinkage_max_m', 1e3, '{:.0f}')} "
            f"| {m('energy_J', fmt='{:.0f}')} | {m('energy_per_m_J', fmt='{:.0f}')} | "
            f"{m('episode_return', fmt='{:.1f}')} |")


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--model", help="model.zip written by train.py")
    src.add_argument("--baseline", help="a scripted baseline of train/baselines.py (with --task)")
    p.add_argument("--task", default=None, help="the baseline's task (traverse, climb, climb_soft, dune)")
    p.add_argument("--algo", default=None, choices=(None,) + C.ALGOS)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed")
    p.add_argument("--out", default=None, help="output folder (default <run>/eval, "
                                               "runs/baselines/<task>/<baseline> for a baseline)")
    p.add_argument("--env-kwargs", default="{}", help="JSON dict of env overrides")
    p.add_argument("--stochastic", action="store_true")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--video-size", default="480x360")
    p.add_argument("--workers", type=int, default=None,
                   help="run the episodes as Ray tasks on a local Ray with this many CPUs")
    p.add_argument("--address", default=None,
                   help="run the episodes as Ray tasks on this Ray cluster (auto, ray://HEAD:10001)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (with Ray)")
    return p


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    if args.episodes < 0:
        raise ValueError(f"--episodes {args.episodes} is invalid: valid range is [0, inf)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers} is invalid: valid range is [1, inf)")
    w, h = (int(a) for a in args.video_size.split("x"))
    overrides = json.loads(args.env_kwargs)
    if args.baseline:
        from baselines import baselines
        if not args.task:
            raise ValueError("--baseline needs --task (traverse, climb, climb_soft, dune)")
        if args.baseline not in baselines(args.task):
            raise ValueError(f"--baseline {args.baseline!r} is not a baseline of task "
                             f"{args.task!r}; valid: {', '.join(baselines(args.task))}")
        env_kwargs = dict(overrides, task=args.task)
        base = dict(baseline=args.baseline, task=args.task)
        out = pathlib.Path(args.out or pathlib.Path("runs/baselines") / args.task / args.baseline)
        name = f"`{args.baseline}` (scripted)"
    else:
        model = pathlib.Path(args.model)
        if not model.is_file():
            raise ValueError(f"--model {model} does not exist")
        cfg_path = model.parent / "config.json"
        cfg = json.loads(cfg_path.read_text()) if cfg_path.is_file() else {}
        env_kwargs = dict(cfg.get("env_kwargs", {}))
        env_kwargs.update(overrides)
        base = dict(model=str(model.resolve()), algo=args.algo or cfg.get("algo", "ppo"),
                    deterministic=not args.stochastic)
        out = pathlib.Path(args.out or model.parent / "eval")
        name = f"{model.parent.name}/{model.name}"
    specs = [dict(base, env_kwargs=env_kwargs, seed=args.seed + k) for k in range(args.episodes)]
    episodes = run_episodes(specs, args.workers, args.address, progress=not args.no_progress)
    video = None
    if episodes and not args.no_video:
        frames = []
        ep0 = episode(specs[0], frames=frames, render=(w, h))
        C.write_video(out / "video.mp4", frames, ep0["render_fps"])
        video = "video.mp4"
    summary = C.summarise(episodes)
    metrics = dict(env_kwargs=env_kwargs, deterministic=not args.stochastic,
                   ray=dict(workers=args.workers, address=args.address)
                   if args.workers is not None or args.address else None,
                   summary=summary, episodes=episodes, video=video,
                   table_row=table_row(name, summary) if episodes else None,
                   **{k: base[k] for k in ("model", "baseline", "task") if k in base})
    C.write_json(out / "metrics.json", metrics)
    print(json.dumps(C.json_safe(summary), indent=2))
    if episodes:
        print(TABLE_HEADER)
        print(metrics["table_row"])
    return metrics


if __name__ == "__main__":
    main()
