"""Evaluate a trained policy on seeded episodes of LooseSoilRover-v0.

    python train/evaluate.py --model runs/traverse_ppo/model.zip --episodes 20 --out runs/traverse_ppo/eval

Loads the model (and ``vecnormalize.pkl`` beside it, if there is one, for
the observation statistics), reads the env's keyword arguments from the
run's ``config.json`` (override with ``--env-kwargs``), runs ``--episodes``
episodes with seeds ``--seed``, ``--seed + 1``, ... (deterministic actions
unless ``--stochastic``) and writes ``metrics.json`` (per episode and
summary: success rate, distance, slip, sinkage, energy, return) and
``video.mp4`` of the first episode (``--no-video`` to skip).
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


def build_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="model.zip written by train.py")
    p.add_argument("--algo", default=None, choices=(None,) + C.ALGOS)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed")
    p.add_argument("--out", default=None, help="output folder (default <run>/eval)")
    p.add_argument("--env-kwargs", default="{}", help="JSON dict of env overrides")
    p.add_argument("--stochastic", action="store_true")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--video-size", default="480x360")
    return p


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    import gymnasium as gym
    import mjsoil  # noqa: F401
    act, cfg = load_policy(args.model, args.algo)
    env_kwargs = dict(cfg.get("env_kwargs", {}))
    env_kwargs.update(json.loads(args.env_kwargs))
    out = pathlib.Path(args.out or pathlib.Path(args.model).parent / "eval")
    w, h = (int(a) for a in args.video_size.split("x"))
    episodes = []
    for k in range(args.episodes):
        video = k == 0 and not args.no_video
        env = gym.make(C.ENV_ID, **env_kwargs, **(dict(render_mode="rgb_array", width=w, height=h)
                                                   if video else {}))
        frames = [] if video else None
        ep = C.run_episode(env, lambda o: act(o, not args.stochastic), args.seed + k, frames=frames)
        if video:
            C.write_video(out / "video.mp4", frames, env.metadata["render_fps"])
        env.close()
        episodes.append(ep)
        print(f"episode {k} seed {ep['seed']}: return {ep['episode_return']:.1f}, "
              f"distance {ep['distance_m']:.2f} m, {ep['termination']}", flush=True)
    metrics = dict(model=str(args.model), env_kwargs=env_kwargs, deterministic=not args.stochastic,
                   summary=C.summarise(episodes), episodes=episodes,
                   video="video.mp4" if not args.no_video and args.episodes else None)
    C.write_json(out / "metrics.json", metrics)
    print(json.dumps(C.json_safe(metrics["summary"]), indent=2))
    return metrics


if __name__ == "__main__":
    main()
