"""Learning curve of a training run from its ``monitor.csv``.

    python train/plot_curve.py runs/traverse_ppo --out docs/rl_traverse_curve.png \
        [--baselines runs/baselines/traverse/baselines.json]

Plots, against environment steps, the episode return and the distance
driven (final x minus start x; the start is x = 0 up to the reset noise) of
every training episode with a rolling mean, and, if given, the scripted
baselines' means as horizontal lines (their return and distance over
seeded evaluation episodes).
"""
from __future__ import annotations

import argparse
import csv
import json
import pathlib

import numpy as np


def read_monitor(path):
    rows = list(csv.reader(open(path)))
    head = rows[1]
    data = {k: [] for k in head}
    for r in rows[2:]:
        for k, v in zip(head, r):
            data[k].append(v)
    out = {k: np.array([float(x) if x not in ("True", "False") else float(x == "True")
                        for x in v]) for k, v in data.items()}
    out["timesteps"] = np.cumsum(out["l"])
    return out


def rolling(y, n):
    if len(y) < 2:
        return y
    n = max(1, min(n, len(y)))
    c = np.cumsum(np.insert(y, 0, 0.0))
    head = c[1:n] / np.arange(1, n)
    return np.concatenate([head, (c[n:] - c[:-n]) / n])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", nargs="+", help="run folder(s) with monitor.csv; several are one run "
                                           "continued (--resume), in order")
    p.add_argument("--out", required=True)
    p.add_argument("--baselines", default=None, help="baselines.json from train/baselines.py")
    p.add_argument("--window", type=int, default=20)
    p.add_argument("--title", default=None)
    a = p.parse_args(argv)
    from matplotlib.figure import Figure
    parts = [read_monitor(pathlib.Path(r) / "monitor.csv") for r in a.run]
    m = {k: np.concatenate([q[k] for q in parts]) for k in parts[0] if k != "timesteps"}
    m["timesteps"] = np.cumsum(m["l"])
    base = json.loads(pathlib.Path(a.baselines).read_text()) if a.baselines else {}
    fig = Figure(figsize=(9, 6.5), dpi=110)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t = m["timesteps"]
    for ax, key, label in ((ax1, "r", "episode return"), (ax2, "x_position", "distance [m]")):
        ax.plot(t, m[key], ".", ms=2.5, color="0.6", label="training episodes")
        ax.plot(t, rolling(m[key], a.window), color="C0", lw=2, label=f"rolling mean ({a.window})")
        for i, (name, s) in enumerate(base.items()):
            k = "episode_return" if key == "r" else "distance_m"
            if s.get(k):
                ax.axhline(s[k]["mean"], color=f"C{i + 1}", ls="--", lw=1.2,
                           label=f"{name} (scripted, {s['episodes']} seeded episodes)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=7, loc="lower right")
    ax2.set_xlabel("environment steps (20 Hz)")
    if "is_success" in m:
        sr = rolling(m["is_success"], a.window)
        ax3 = ax2.twinx()
        ax3.plot(t, sr, color="C3", lw=1, alpha=0.7)
        ax3.set_ylabel("success rate (rolling)", color="C3")
        ax3.set_ylim(-0.02, 1.02)
    fig.suptitle(a.title or f"PPO on LooseSoilRover-v0 ({pathlib.Path(a.run[0]).name})", fontsize=10)
    fig.tight_layout()
    pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out)
    print(f"wrote {a.out}: {len(t)} episodes, {int(t[-1]) if len(t) else 0} steps")


if __name__ == "__main__":
    main()
