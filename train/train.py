"""Train a policy on LooseSoilRover-v0 with stable-baselines3.

    python train/train.py --task traverse --algo ppo --n-envs 2 --out runs/traverse_ppo

Hyperparameters come from ``train/configs/<task>.yaml`` (one block per
algorithm, rl-baselines3-zoo style); command-line options override
``n_timesteps`` (``--timesteps``), ``n_envs`` and ``normalize``. Writes into
``--out``: ``model.zip``, ``vecnormalize.pkl`` (with ``--normalize``),
``config.json`` (what was run), ``monitor.csv`` (every training episode:
return, length, wall time, success, final x, energy), ``checkpoints/``,
``tb/`` (TensorBoard) and ``train_summary.json``. ``--time-budget`` [s]
stops training after that much wall time (the model is saved either way);
``--resume model.zip`` continues a run (use another ``--out``, or the same:
monitor.csv is then started anew, so keep a copy).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import _common as C  # noqa: E402


def _progress_callback(total: int):
    """SB3's own bar needs tqdm *and* rich; without rich, a tqdm callback."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmCallback(BaseCallback):
        def _on_training_start(self):
            from tqdm.auto import tqdm
            self.bar = tqdm(total=total, unit="step", dynamic_ncols=True, mininterval=2.0)

        def _on_step(self):
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self):
            self.bar.close()

    return TqdmCallback()


def _budget_callback(seconds: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class WallBudget(BaseCallback):
        def _on_training_start(self):
            self.t0 = time.perf_counter()

        def _on_step(self):
            return time.perf_counter() - self.t0 < seconds

    return WallBudget()


def _critic_warmup_callback(steps: int):
    """The first ``steps`` timesteps train the value function only: the
    actor's parameters (mean and log std) are frozen, so that a cloned
    policy is not moved by advantages from a critic that has not yet
    learned its returns."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def _actor(self):
            pol = self.model.policy
            ps = list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters())
            return ps + ([pol.log_std] if hasattr(pol, "log_std") else [])

        def _set(self, frozen):
            for p in self._actor():
                p.requires_grad_(not frozen)

        def _on_training_start(self):
            self._set(self.model.num_timesteps < steps)

        def _on_rollout_end(self):
            self._set(self.model.num_timesteps < steps)

        def _on_step(self):
            return True

        def _on_training_end(self):
            self._set(False)

    return CriticWarmup()


def _set_log_std(model, by_prefix: dict, names: list[str]) -> dict:
    """Exploration noise per actuator: ``log_std`` of the actions whose
    actuator name starts with a key of ``by_prefix`` set to its value.
    Returns {actuator: log std} for what was set."""
    import torch
    pol = model.policy
    if not hasattr(pol, "log_std"):
        raise ValueError("log_std_by_actuator needs a policy with a state-independent log_std (PPO)")
    done = {}
    with torch.no_grad():
        for i, n in enumerate(names):
            for prefix, val in by_prefix.items():
                if n.startswith(prefix):
                    pol.log_std[i] = float(val)
                    done[n] = float(val)
    unknown = [k for k in by_prefix if not any(n.startswith(k) for n in names)]
    if unknown:
        raise ValueError(f"log_std_by_actuator: no actuator starts with {unknown}; actuators: "
                         f"{', '.join(names)}")
    return done


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="traverse", help="traverse | climb | dune (config train/configs/<task>.yaml)")
    p.add_argument("--algo", default="ppo", choices=C.ALGOS)
    p.add_argument("--config", default=None, help="another YAML config file")
    p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, default=None, help="override n_envs (workers)")
    p.add_argument("--normalize", dest="normalize", action="store_true", default=None,
                   help="VecNormalize observations and rewards")
    p.add_argument("--no-normalize", dest="normalize", action="store_false")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="output folder (default runs/<task>_<algo>_s<seed>)")
    p.add_argument("--checkpoint-freq", type=int, default=50_000, help="steps between checkpoints (0: none)")
    p.add_argument("--time-budget", type=float, default=None, help="stop after this many wall seconds")
    p.add_argument("--env-kwargs", default="{}", help="JSON dict merged into the config's env_kwargs")
    p.add_argument("--start-method", default="forkserver", choices=("fork", "forkserver", "spawn"))
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--bc-init", default=None, metavar="BASELINE",
                   help="start from a behaviour clone of this scripted baseline "
                        "(train/baselines.py names, e.g. wheels_only for climb)")
    p.add_argument("--bc-episodes", type=int, default=10, help="demonstration episodes for --bc-init")
    p.add_argument("--bc-only", action="store_true", help="save the behaviour clone, no RL")
    p.add_argument("--resume", default=None,
                   help="continue from a saved model.zip (its vecnormalize.pkl beside it is loaded)")
    return p


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    import torch
    torch.set_num_threads(1)
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = C.load_config(args.task, args.algo, args.config)
    env_kwargs = dict(cfg.pop("env_kwargs"))
    env_kwargs.update(json.loads(args.env_kwargs))
    total = int(args.timesteps if args.timesteps is not None else cfg.pop("n_timesteps", 100_000))
    cfg.pop("n_timesteps", None)
    n_envs = int(args.n_envs if args.n_envs is not None else cfg.pop("n_envs", 1))
    cfg.pop("n_envs", None)
    normalize = bool(args.normalize if args.normalize is not None else cfg.pop("normalize", False))
    cfg.pop("normalize", None)
    policy = cfg.pop("policy", "MlpPolicy")
    # exploration and fine-tuning controls (not SB3 arguments)
    log_std_by_actuator = dict(cfg.pop("log_std_by_actuator", None) or {})
    critic_warmup = int(cfg.pop("critic_warmup_steps", 0))
    bc_bound_sigmas = float(cfg.pop("bc_bound_sigmas", 0.0))
    if n_envs < 1:
        raise ValueError(f"--n-envs {n_envs} is invalid: at least 1")
    out = pathlib.Path(args.out or f"runs/{args.task}_{args.algo}_s{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    run_cfg = dict(task=args.task, algo=args.algo, seed=args.seed, timesteps=total, n_envs=n_envs,
                   normalize=normalize, policy=policy, env_kwargs=env_kwargs, hyperparameters=cfg,
                   log_std_by_actuator=log_std_by_actuator, critic_warmup_steps=critic_warmup,
                   bc_bound_sigmas=bc_bound_sigmas,
                   start_method=args.start_method, time_budget_s=args.time_budget)
    C.write_json(out / "config.json", run_cfg)

    venv = C.make_vec_env(n_envs, env_kwargs, seed=args.seed, start_method=args.start_method,
                          monitor=out / "monitor.csv")
    Algo = dict(ppo=PPO, sac=SAC)[args.algo]
    tb = None if args.no_tensorboard else str(out / "tb")
    if args.resume:
        resume = pathlib.Path(args.resume)
        vn = resume.parent / "vecnormalize.pkl"
        if normalize:
            venv = VecNormalize.load(str(vn), venv) if vn.is_file() else \
                VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=cfg.get("gamma", 0.99))
        model = Algo.load(str(resume), env=venv, device="cpu", tensorboard_log=tb)
    else:
        if normalize:
            venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=cfg.get("gamma", 0.99))
        model = Algo(policy, venv, seed=args.seed, verbose=0, device="cpu", tensorboard_log=tb, **cfg)
        if log_std_by_actuator:
            probe = C.make_env(env_kwargs)()
            names = probe.unwrapped.physics.actuator_names()
            probe.close()
            run_cfg["log_std_set"] = _set_log_std(model, log_std_by_actuator, names)
    if args.bc_init:
        import bc
        t_bc = time.perf_counter()
        obs, acts, demo = bc.demonstrations(args.task, args.bc_init, env_kwargs,
                                            args.bc_episodes, args.seed)
        fit = bc.clone(model, venv, obs, acts, seed=args.seed, bound_sigmas=bc_bound_sigmas)
        run_cfg["behaviour_cloning"] = dict(
            fit, baseline=args.bc_init, episodes=demo, wall_s=time.perf_counter() - t_bc,
            demo_successes=sum(e["success"] for e in demo))
        C.write_json(out / "config.json", run_cfg)
        print(f"behaviour clone of {args.bc_init}: {fit['samples']} samples from "
              f"{len(demo)} episodes ({run_cfg['behaviour_cloning']['demo_successes']} "
              f"successes), action MSE {fit['mse_before']:.3g} -> {fit['mse_after']:.3g}")
        if args.bc_only:
            model.save(out / "model.zip")
            if normalize:
                venv.save(str(out / "vecnormalize.pkl"))
            venv.close()
            C.write_json(out / "train_summary.json", dict(run_cfg, timesteps_done=0))
            return dict(run_cfg, timesteps_done=0)
    cbs = []
    if args.checkpoint_freq > 0:
        cbs.append(CheckpointCallback(save_freq=max(args.checkpoint_freq // n_envs, 1),
                                      save_path=str(out / "checkpoints"), name_prefix="model",
                                      save_vecnormalize=normalize))
    if args.time_budget is not None:
        cbs.append(_budget_callback(args.time_budget))
    if critic_warmup > 0:
        cbs.append(_critic_warmup_callback(critic_warmup))
    if not args.no_progress:
        cbs.append(_progress_callback(total))
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=total, callback=CallbackList(cbs), tb_log_name=args.algo,
                    progress_bar=False, reset_num_timesteps=not args.resume)
    finally:
        wall = time.perf_counter() - t0
        model.save(out / "model.zip")
        if normalize:
            venv.save(str(out / "vecnormalize.pkl"))
        venv.close()
    summary = dict(run_cfg, timesteps_done=int(model.num_timesteps), wall_s=wall,
                   steps_per_s=model.num_timesteps / wall if wall > 0 else None,
                   model=str(out / "model.zip"),
                   vecnormalize=str(out / "vecnormalize.pkl") if normalize else None)
    C.write_json(out / "train_summary.json", summary)
    print(json.dumps(C.json_safe(summary), indent=2))
    return summary


if __name__ == "__main__":
    main()
