"""Smoke test of train/: a few hundred PPO steps with 2 workers, save,
reload, seeded evaluation with metrics and a video; the scripted baselines."""
import importlib.util
import json
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")
pytest.importorskip("yaml")


def _script(name):
    path = ROOT / "train" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"mjsoil_train_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


SMALL_PPO = """
ppo:
  env_kwargs: {task: traverse, goal_distance: 0.6}
  n_timesteps: 256
  n_envs: 2
  normalize: true
  policy: MlpPolicy
  n_steps: 64
  batch_size: 64
  n_epochs: 2
  policy_kwargs: {net_arch: [16, 16]}
"""


def test_train_save_reload_evaluate(tmp_path):
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL_PPO)
    out = tmp_path / "run"
    train = _script("train")
    s = train.main(["--task", "traverse", "--algo", "ppo", "--config", str(cfg), "--n-envs", "2",
                    "--out", str(out), "--no-progress", "--checkpoint-freq", "128", "--seed", "3"])
    assert s["timesteps_done"] >= 256
    for f in ("model.zip", "vecnormalize.pkl", "config.json", "train_summary.json", "monitor.csv"):
        assert (out / f).is_file(), f
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "tb").rglob("events.out.tfevents.*"))

    ev = _script("evaluate")
    kw = json.dumps({"max_episode_steps": 12})
    m = ev.main(["--model", str(out / "model.zip"), "--episodes", "2", "--seed", "7",
                 "--out", str(tmp_path / "eval"), "--env-kwargs", kw, "--video-size", "64x48"])
    assert (tmp_path / "eval" / "metrics.json").is_file()
    assert (tmp_path / "eval" / "video.mp4").stat().st_size > 0
    saved = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert saved["summary"]["episodes"] == 2
    assert [e["seed"] for e in saved["episodes"]] == [7, 8]
    # evaluation is seeded: the same seeds give the same numbers
    m2 = ev.main(["--model", str(out / "model.zip"), "--episodes", "1", "--seed", "7",
                  "--out", str(tmp_path / "eval2"), "--env-kwargs", kw, "--no-video"])
    assert m2["episodes"][0]["episode_return"] == m["episodes"][0]["episode_return"]


def test_scripted_baselines_run():
    b = _script("baselines")
    assert set(b.baselines("climb")) == {"peristaltic", "peristaltic_pure", "wheels_only"}
    r = b.evaluate_baseline("traverse", "constant_drive", episodes=1, env_kwargs=dict(goal_distance=0.4))
    ep = r["episodes"][0]
    # the goal lies 0.4 m from the nominal start; the episode starts within the
    # reset noise (2 cm) of it
    assert ep["success"] and ep["distance_m"] >= 0.4 - 0.02 and ep["energy_J"] > 0
    assert 0.0 <= ep["slip_mean"] < 0.5
    with pytest.raises(ValueError, match="constant_drive"):
        b.evaluate_baseline("traverse", "moonwalk", episodes=1)


def test_behaviour_clone_fits_the_baseline(tmp_path):
    """--bc-init: the clone's mean action reproduces the scripted baseline's
    recorded actions (the fit's error drops by orders of magnitude)."""
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL_PPO.replace("goal_distance: 0.6", "goal_distance: 0.3"))
    out = tmp_path / "bc"
    train = _script("train")
    s = train.main(["--task", "traverse", "--algo", "ppo", "--config", str(cfg), "--n-envs", "1",
                    "--out", str(out), "--no-progress", "--bc-init", "constant_drive",
                    "--bc-episodes", "1", "--bc-only"])
    fit = s["behaviour_cloning"]
    assert fit["samples"] > 5 and fit["baseline"] == "constant_drive"
    assert fit["mse_after"] < 1e-2 * fit["mse_before"]
    assert (out / "model.zip").is_file() and (out / "vecnormalize.pkl").is_file()


def test_evaluation_on_local_ray_matches_the_serial_run(tmp_path):
    """train/evaluate.py --workers 1: the episodes of a saved policy and of a
    scripted baseline run as Ray tasks (the study tool's Ray setup) and give
    the serial run's numbers bit for bit, in seed order; the metrics table
    row is written with the summary."""
    pytest.importorskip("ray")
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL_PPO.replace("n_envs: 2", "n_envs: 1").replace("n_timesteps: 256",
                                                                        "n_timesteps: 64"))
    out = tmp_path / "run"
    _script("train").main(["--task", "traverse", "--algo", "ppo", "--config", str(cfg),
                           "--n-envs", "1", "--out", str(out), "--no-progress",
                           "--no-tensorboard", "--checkpoint-freq", "0"])
    ev = _script("evaluate")
    kw = {"max_episode_steps": 10}
    pol = dict(model=str(out / "model.zip"), algo="ppo", deterministic=True,
               env_kwargs=dict(kw, task="traverse", goal_distance=0.6))
    base = dict(baseline="constant_drive", task="traverse",
                env_kwargs=dict(kw, task="traverse", goal_distance=0.6))
    specs = [dict(pol, seed=7), dict(base, seed=7), dict(pol, seed=8)]
    serial = ev.run_episodes(specs)
    on_ray = ev.run_episodes(specs, workers=1, progress=False)
    assert [e["seed"] for e in on_ray] == [7, 7, 8]
    for a, b in zip(serial, on_ray):
        for k in ("episode_return", "distance_m", "energy_J", "slip_mean", "sinkage_max_m",
                  "length"):
            assert a[k] == b[k], k
    # the baseline drives (full throttle), the barely trained policy does not
    # do the same: the two are distinct episodes, not one result copied
    assert on_ray[1]["distance_m"] > 0.05 and on_ray[1]["energy_J"] > 0
    assert on_ray[0]["energy_J"] != on_ray[1]["energy_J"]
    m = ev.main(["--baseline", "constant_drive", "--task", "traverse", "--episodes", "2",
                 "--seed", "7", "--out", str(tmp_path / "b"), "--no-video",
                 "--env-kwargs", json.dumps(dict(kw, goal_distance=0.6))])
    assert m["episodes"][0]["episode_return"] == on_ray[1]["episode_return"]
    assert m["table_row"].startswith("| `constant_drive` (scripted) | ")
    with pytest.raises(ValueError, match="constant_drive"):
        ev.main(["--baseline", "moonwalk", "--task", "traverse", "--episodes", "1"])
