"""The ball experiment of the paper's §4.2: a MuJoCo ball loaded on each
agglomerate, its penetration and its recovery when the load is removed.

A bed of each preset is settled once, 2D (grains in the x–z plane, the ball
a MuJoCo sphere on x/z slides and a y hinge) or 3D (a square bed, the ball
on a free joint); MuJoCo gravity is off. For each load the ball starts
resting on the surface and is pushed down by a force, the
"weight", that ramps up quasi-statically, holds, ramps back to zero and stays
off (a dead load dropped on a plastic medium would go about twice as deep).
Measured:

- ``penetration``: depth of the ball's bottom below the initial surface at
  the end of the hold [m];
- ``residual``: depth of the dent the ball leaves once the load has been
  off for a while [m]: how much lower than at first the ball would rest if
  put down there again (the ball, weightless then, may stay in the dent or
  be thrown off by the bed's spring-back);
- ``recovery`` = 1 - residual/penetration: 1 elastic, 0 fully plastic;
- ``compacted``: the bed's pairs in the compressed state of the
  two-minimum law (:func:`compacted_pairs`) before the load, at the end of
  the hold and at the end (0 for the one-minimum beds): a pair the ball
  pushed over the barrier into the deeper well stays there, the permanent
  part of the dent.

Regimes: *sinking* if the ball went in deeper than its own diameter (it goes
through; the run stops there), else *elastic* if the recovery is at least :data:`ELASTIC_RECOVERY`,
else *plastic* (a permanent dent).

The report goes into ``agglomerates.md`` between the markers of its own
block (:func:`update_doc`): the hand-written text around it stays.
"""
from __future__ import annotations

import numpy as np

from .. import _validate as v
from ..cosim.grain_coupler import GrainCoupling
from ..grains import Agglomerate
from ..grains import presets as _presets
from ..grains.presets import get as _get

#: the agglomerates of §4.2, with the paper's labels (its "3b", "3c", "4")
AGGLOMERATES = {"agglomerate_2b": "Fig. 2b (paper 3b)", "agglomerate_2c": "Fig. 2c (paper 3c)",
                "agglomerate_3": "Fig. 3 (paper 4)"}
#: the paper's qualitative results (§4.2)
PAPER = {"agglomerate_2b": ("low", "average"), "agglomerate_2c": ("high", "low"),
         "agglomerate_3": ("average", "high")}
#: recovery above which a load is called elastic
ELASTIC_RECOVERY = 0.8
#: ball radius [m], bed width and depth [m] (2D)
BALL_RADIUS = 0.012
WIDTH, DEPTH = 0.16, 0.05
#: the 3D bed: a square WIDTH3 on a side [m], DEPTH3 deep [m] (2.5 ball
#: diameters across, 1.5 deep: the walls are felt at the deepest loads)
WIDTH3, DEPTH3 = 0.06, 0.035
#: default loads [N]: 2D (on a one-grain slab) and 3D (a ball on a bed)
LOADS = {2: (0.01, 2.0, 13), 3: (0.3, 30.0, 5)}
#: settling time of a fresh bed [s] (the mixed bed of Fig. 2c rearranges for ~0.6 s)
SETTLE = 0.8
#: phases [s]: load ramp, hold, unload ramp, rest
PHASES = (0.25, 0.15, 0.1, 0.15)

_MJCF = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 0" integrator="implicitfast"/>
  <visual><global offwidth="{w}" offheight="{h}"/></visual>
  <worldbody>
    <light pos="0 -0.3 0.5" dir="0 0.5 -1"/>
    <body name="ball" pos="{x} {y} {z}">
      {joints}
      <geom name="ball" type="sphere" size="{r}" mass="{m}" contype="0" conaffinity="0"
            rgba="0.75 0.2 0.15 1"/>
    </body>
  </worldbody>
</mujoco>
"""
_JOINTS = {2: """<joint name="bx" type="slide" axis="1 0 0"/>
      <joint name="bz" type="slide" axis="0 0 1"/>
      <joint name="by" type="hinge" axis="0 1 0"/>""", 3: """<freejoint name="ball"/>"""}


def settled_bed(preset: str, seed: int = 0, dims: int = 2, vacancies: float = 0.0) -> Agglomerate:
    """The ball test's bed of ``preset``: grains on the hexagonal lattice of
    :meth:`Agglomerate.bed` (kinds drawn with ``seed``), settled
    :data:`SETTLE` s. ``vacancies`` in [0, 0.5]: the fraction of the
    lattice's grains taken out at random before settling (seeded by
    ``1000 + seed``), point defects in the one-size beds' crystal (default
    0: the lattice as laid, the table's beds)."""
    f = v.in_range("vacancies", vacancies, 0.0, 0.5)
    kinds, fr = _get(preset)
    ext = (0.0, WIDTH) if dims == 2 else (0.0, WIDTH3, 0.0, WIDTH3)
    ag = Agglomerate.bed(kinds, fractions=fr, dims=dims, extent=ext,
                         depth=DEPTH if dims == 2 else DEPTH3, seed=seed)
    if f > 0.0:
        keep = np.sort(np.random.default_rng(1000 + seed).permutation(ag.n)[int(round(f * ag.n)):])
        ag = Agglomerate(kinds, ag.pos[keep], ag.lo, ag.hi, typ=ag.typ[keep])
    ag.settle(SETTLE)
    return ag


def _centre(ag: Agglomerate):
    """The middle of the bed's top: ``(x, y)`` [m] (y = 0 in 2D)."""
    return 0.5 * (ag.lo[0] + ag.hi[0]), (0.5 * (ag.lo[1] + ag.hi[1]) if ag.dims == 3 else 0.0)


def ball_rest_height(ag: Agglomerate, x: float, y: float = 0.0) -> float:
    """Height [m] at which the bottom of the ball, put down at ``x`` (and
    ``y`` in 3D) [m], would rest on the bed: the highest grain surface under
    the ball, ``max h(x') - R + sqrt(R^2 - |x' - x|^2)`` over its circle
    (2D) or disc (3D)."""
    u = BALL_RADIUS * np.linspace(-0.95, 0.95, 39)
    if ag.dims == 2:
        lift = BALL_RADIUS - np.sqrt(BALL_RADIUS ** 2 - u ** 2)
        return float((ag.height(x + u) - lift).max())
    ux, uy = (a.ravel() for a in np.meshgrid(u, u))
    keep = ux ** 2 + uy ** 2 < (0.95 * BALL_RADIUS) ** 2
    ux, uy = ux[keep], uy[keep]
    lift = BALL_RADIUS - np.sqrt(BALL_RADIUS ** 2 - ux ** 2 - uy ** 2)
    return float((ag.height(x + ux, y + uy) - lift).max())


def _ball_model(ag: Agglomerate, x: float, y: float, z: float, size=(480, 360)):
    import mujoco
    dt = 0.9 * ag.stable_dt(extra_stiffness=ag.kinds[0].stiffness)
    # a ball of the grains' material (in 2D: the slab's inertia doesn't matter quasi-statically)
    mass = ag.kinds[0].density * 4.0 / 3.0 * np.pi * BALL_RADIUS ** 3
    model = mujoco.MjModel.from_xml_string(_MJCF.format(
        dt=f"{dt:.6g}", x=x, y=y, z=z, r=BALL_RADIUS, m=mass, joints=_JOINTS[ag.dims],
        w=size[0], h=size[1]))
    return model, mujoco.MjData(model)


def compacted_pairs(ag: Agglomerate) -> int:
    """How many pairs of the bed sit in the compressed state of the
    two-minimum law (Fig. 3): closer than the top of the barrier between its
    two wells, ``r0 - compact_gap / 2`` [m] (the pair's weaker kind's gap, as
    in :func:`mjsoil.grains.params.pair_profile`). 0 for beds of other laws."""
    two = np.array([k.law == "two_minima" for k in ag.kinds])
    if not two.any():
        return 0
    p = ag.pairs
    i, j = p[:, 0], p[:, 1]
    ok = two[ag.typ[i]] & two[ag.typ[j]]
    i, j = i[ok], j[ok]
    gap = np.array([k.compact_gap for k in ag.kinds])
    barrier = ag.rad[i] + ag.rad[j] - 0.5 * np.minimum(gap[ag.typ[i]], gap[ag.typ[j]])
    return int(np.count_nonzero(np.linalg.norm(ag.pos[j] - ag.pos[i], axis=1) < barrier))


def load_test(ag: Agglomerate, load: float, *, record: bool = False, frames=None) -> dict:
    """One loading cycle of the ball under ``load`` [N] on the settled bed
    ``ag`` (restored to its settled state first). ``frames``: a callable
    ``frames(model, data, ag, t)`` called at every step (a video's
    recorder, :class:`mjsoil.tools.balltest_video.Recorder`)."""
    ag.reset()
    x0, y0 = _centre(ag)
    surface = ball_rest_height(ag, x0, y0)
    model, data = _ball_model(ag, x0, y0, surface + BALL_RADIUS)
    cp = GrainCoupling(model, data, ag)
    body = model.body("ball").id
    dt = model.opt.timestep
    t_up, t_hold, t_down, t_rest = PHASES
    times = np.cumsum([0.0, t_up, t_hold, t_down, t_rest])
    n = int(round(times[-1] / dt))
    trace_t, trace_f, trace_p = [], [], []
    pen_load = None
    compact0, compact_load = compacted_pairs(ag), None
    every = max(1, n // 200)
    for k in range(n):
        t = k * dt
        if t < times[1]:
            w = load * t / t_up
        elif t < times[2]:
            w = load
        elif t < times[3]:
            w = load * (1.0 - (t - times[2]) / t_down)
        else:
            w = 0.0
        data.xfrc_applied[body, 2] = -w
        cp.step(1)
        if frames is not None:
            frames(model, data, ag, t + dt)
        pen = surface - (data.xpos[body, 2] - BALL_RADIUS)
        if record and k % every == 0:
            trace_t.append(round(t, 6)); trace_f.append(round(w, 6)); trace_p.append(round(pen, 7))
        if pen > 2.0 * BALL_RADIUS:
            break                           # sunk: the ball goes through
        if pen_load is None and t + dt >= times[2]:
            pen_load = pen
            compact_load = compacted_pairs(ag)
    sinking = pen > 2.0 * BALL_RADIUS
    if sinking:                 # never unloaded: no dent, no recovery to speak of
        pen_load, residual, recovery = pen, float("nan"), float("nan")
    else:
        residual = surface - ball_rest_height(ag, float(data.xpos[body, 0]),
                                              float(data.xpos[body, 1]))
        recovery = 1.0 - residual / pen_load if pen_load > 0 else 1.0
    regime = "sinking" if sinking else ("elastic" if recovery >= ELASTIC_RECOVERY else "plastic")
    out = dict(load=load, penetration=float(pen_load), residual=float(residual),
               recovery=float(recovery), regime=regime,
               compacted=(compact0, compact_load if compact_load is not None
                          else compacted_pairs(ag), compacted_pairs(ag)))
    if record:
        out["trace"] = dict(t=trace_t, load=trace_f, penetration=trace_p)
    return out


def run(loads=None, presets=tuple(AGGLOMERATES), seed: int = 0, progress=None,
        dims: int = 2) -> dict:
    """The experiment on each preset for each load [N] (default
    :data:`LOADS`), on a ``dims``-D bed."""
    loads = np.geomspace(*LOADS[dims]) if loads is None else np.asarray(loads, float)
    res = {}
    for p in presets:
        ag = settled_bed(p, seed, dims)
        rows = []
        for f in loads:
            rows.append(load_test(ag, float(f), record=True))
            if progress:
                progress(p, rows[-1])
        res[p] = dict(n_grains=ag.n, rows=rows)
    return res


# ------------------------------------------------------------------ report
_RANK = {"low": 0, "average": 1, "high": 2}


def summarize(res: dict) -> dict:
    """Per preset: the smallest load that sinks [N] (inf if none), the
    penetration at the largest load every preset carries without sinking
    (the common reference load), and the plasticity = residual/penetration
    at the heaviest load that does not sink, and its mean over all the loads
    that do not sink."""
    ref = None
    for p, r in res.items():
        ok = [row["load"] for row in r["rows"] if row["regime"] != "sinking"]
        top = max(ok) if ok else min(row["load"] for row in r["rows"])
        ref = top if ref is None else min(ref, top)
    out = {}
    for p, r in res.items():
        rows = r["rows"]
        sink = [row["load"] for row in rows if row["regime"] == "sinking"]
        held = [row for row in rows if row["regime"] != "sinking"]
        at_ref = min(rows, key=lambda row: abs(row["load"] - ref))
        last = max(held, key=lambda row: row["load"]) if held else None
        out[p] = dict(sinking_load=min(sink) if sink else float("inf"), ref_load=ref,
                      penetration_at_ref=at_ref["penetration"],
                      plasticity=(last["residual"] / last["penetration"]) if last else float("nan"),
                      plasticity_load=last["load"] if last else float("nan"),
                      plasticity_mean=float(np.mean([max(0.0, q["residual"] / q["penetration"])
                                                     for q in held])) if held else float("nan"),
                      regimes=sorted({row["regime"] for row in rows}))
    # ranks (0 low .. 2 high) of penetrability (low sinking load, deep at ref) and plasticity
    names = list(out)
    pen_key = {p: (-out[p]["sinking_load"], out[p]["penetration_at_ref"]) for p in names}
    for i, p in enumerate(sorted(names, key=lambda q: pen_key[q])):
        out[p]["penetrability_rank"] = i
    for i, p in enumerate(sorted(names, key=lambda q: out[q]["plasticity_mean"])):
        out[p]["plasticity_rank"] = i
    return out


def plot(res: dict, folder, dims: int = 2) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pathlib
    folder = pathlib.Path(folder)
    marks = {"elastic": "o", "plastic": "s", "sinking": "x"}
    fig, ax = plt.subplots(figsize=(6, 4))
    for p, r in res.items():
        rows = r["rows"]
        line, = ax.plot([q["load"] for q in rows], [1e3 * q["penetration"] for q in rows],
                        "-", label=f"{p} ({AGGLOMERATES[p]})")
        held = [q for q in rows if q["regime"] != "sinking"]
        ax.plot([q["load"] for q in held], [1e3 * q["residual"] for q in held], ":",
                color=line.get_color())
        for q in rows:
            ax.plot(q["load"], 1e3 * q["penetration"], marks[q["regime"]], color=line.get_color())
    ax.axhline(2e3 * BALL_RADIUS, color="k", lw=0.5)
    ax.set_xscale("log")
    ax.set_xlabel("load on the ball [N] (2D bed, one grain-diameter slab)" if dims == 2
                  else "load on the ball [N] (3D bed)")
    ax.set_ylabel("penetration (—), dent (···) [mm]")
    ax.set_title("ball test: o elastic, s plastic, x sinking")
    ax.legend(fontsize=7)
    fig.tight_layout()
    pre = "balltest" if dims == 2 else "balltest3d"
    f1 = folder / f"{pre}_penetration.png"
    fig.savefig(f1, dpi=120)
    plt.close(fig)
    fig, axs = plt.subplots(1, len(res), figsize=(4 * len(res), 3.6), sharey=True, squeeze=False)
    for ax, (p, r) in zip(axs[0], res.items()):
        for q in r["rows"]:
            tr = q["trace"]
            ax.plot(1e3 * np.asarray(tr["penetration"]), tr["load"], lw=0.8,
                    label=f"{q['load']:.3g} N {q['regime']}")
        ax.set_xlim(-1, 2e3 * BALL_RADIUS + 2)
        ax.set_xlabel("penetration [mm]")
        ax.set_title(f"{p}", fontsize=9)
        ax.legend(fontsize=6)
    axs[0, 0].set_ylabel("load [N]")
    fig.suptitle("the ball's penetration through loading and unloading (once weightless "
                 "it may be thrown out of its dent)")
    fig.tight_layout()
    f2 = folder / f"{pre}_unloading.png"
    fig.savefig(f2, dpi=120)
    plt.close(fig)
    return [f1, f2]


def markdown(res: dict, summary: dict, dims: int = 2) -> str:
    """The report of a run on ``dims``-D beds: a ``##`` section (its own
    block of ``agglomerates.md``, :func:`update_doc`)."""
    words = ["low", "average", "high"]
    pre = "balltest" if dims == 2 else "balltest3d"
    if dims == 2:
        setup = (f"a 2D bed (grains in the x–z plane, a slab one grain diameter thick) "
                 f"{WIDTH * 100:.0f} cm wide, filled {DEPTH * 100:.0f} cm deep")
        ball = "on x/z slides and a y hinge"
    else:
        setup = (f"a 3D bed {WIDTH3 * 100:.0f} cm × {WIDTH3 * 100:.0f} cm, filled "
                 f"{DEPTH3 * 100:.1f} cm deep (floor and side walls rigid)")
        ball = "on a free joint"
    L = [f"## The ball test on {dims}D beds", "",
         f"Generated by `mjsoil balltest --dims {dims} --out docs` (module "
         f"`mjsoil.tools.balltest`); every number in this section is measured in that run.", "",
         f"Setup: {setup} and settled "
         f"{SETTLE} s; a MuJoCo sphere of radius {BALL_RADIUS * 1e3:.0f} mm {ball}, coupled "
         f"through "
         f"`mjsoil.cosim.grain_coupler.GrainCoupling` (mj_step1 → grain contact forces → "
         f"`xfrc_applied` → mj_step2 → grains). The load (the ball's weight; MuJoCo gravity "
         f"off) ramps up over {PHASES[0]} s, holds {PHASES[1]} s, ramps down over {PHASES[2]} s "
         f"and stays off {PHASES[3]} s. Penetration: the ball's bottom below the initial "
         f"surface at the end of the hold; dent: how much lower the ball would rest if put "
         f"back after unloading; recovery = 1 − dent/penetration. Regimes: sinking if the "
         f"ball went deeper than its diameter, elastic if recovery ≥ {ELASTIC_RECOVERY}, "
         f"else plastic.", "",
         "Presets (`mjsoil.grains.presets`): 2 mm quartz grains, `agglomerate_2b` one "
         "cohesion for every pair, `agglomerate_2c` two kinds (2 mm and 3 mm, thresholds "
         f"S = {_presets.MIX_BREAK[0]:g} d and S′ = {_presets.MIX_BREAK[1]:g} d) mixed half "
         "and half, joined by the weaker law, with the sand's tangential spring (stiction) "
         f"and contacts {_presets.MIX_OVERLAP / 0.01:g}× softer, `agglomerate_3` the "
         f"two-minimum profile (compressed state {_presets.COMPACT_RATIO:g} d inside "
         "contact). *Compressed pairs* (two-minimum bed only): pairs past the barrier into "
         "the deeper, compressed well, before loading / at the end of the hold / after "
         "unloading.", ""]
    for p, r in res.items():
        two = any(q.get("compacted", (0, 0, 0))[1] for q in r["rows"]) or p == "agglomerate_3"
        L += [f"### {p} — {AGGLOMERATES[p]}, {r['n_grains']} grains ({dims}D)", "",
              "| load [N] | penetration [mm] | dent after unloading [mm] | recovery | regime |"
              + (" compressed pairs |" if two else ""),
              "|---:|---:|---:|---:|---|" + ("---:|" if two else "")]
        for q in r["rows"]:
            dent = "—" if q["regime"] == "sinking" else f"{q['residual'] * 1e3:.2f}"
            rec = "—" if q["regime"] == "sinking" else f"{q['recovery']:.2f}"
            cp = " {0} / {1} / {2} |".format(*q["compacted"]) if two else ""
            L.append(f"| {q['load']:.3g} | {q['penetration'] * 1e3:.2f} | {dent} | {rec} | "
                     f"{q['regime']} |{cp}")
        L.append("")
    ref = next(iter(summary.values()))["ref_load"]
    L += [f"### The paper's table, measured ({dims}D)", "",
          f"Penetrability: the smallest load that sinks the ball, and the penetration at "
          f"{ref:.3g} N (the largest load that sinks none). Plasticity: dent/penetration "
          f"at the heaviest load each bed carries without sinking, and its mean over all "
          f"loads that do not sink (ranked; a negative dent, the bed sprung back above its "
          f"start, counts 0). Ranks are within "
          f"these three agglomerates.", "",
          "| model | sinking load [N] | penetration at ref. [mm] | plasticity (mean) | "
          "penetrability: measured / paper | plasticity: measured / paper |",
          "|---|---:|---:|---:|---|---|"]
    agree = True
    for p, s in summary.items():
        pp, pl = PAPER[p]
        mp, ml = words[s["penetrability_rank"]], words[s["plasticity_rank"]]
        agree &= (mp == pp) and (ml == pl)
        L.append(f"| {p} ({AGGLOMERATES[p]}) | {s['sinking_load']:.3g} | "
                 f"{s['penetration_at_ref'] * 1e3:.2f} | {s['plasticity']:.2f} "
                 f"(at {s['plasticity_load']:.3g} N; mean {s['plasticity_mean']:.2f}) | "
                 f"{mp} / {pp} | {ml} / {pl} |")
    L.append("")
    L.append("The measured ordering " + ("matches" if agree else "does **not** fully match")
             + " the paper's table.")
    L.append("")
    if dims == 3:
        L += ["![penetration vs load]({0}_penetration.png)".format(pre), "",
              "![loading and unloading]({0}_unloading.png)".format(pre), ""]
        return "\n".join(L)
    L += ["#### Reading", "",
          "- Penetrability is read as the load that sinks the ball, ties broken by the "
          "penetration at the reference load.",
          "- The paper defines plasticity as the agglomerate's \"capacity to go back to "
          "the initial state\" but calls the crumbly two-minimum soil the *most* plastic, "
          "so the table above reads plasticity the usual way: the share of the "
          "penetration that stays as a dent. Read literally (plasticity = recovery) the "
          "ranks of the mean recovery would be the reverse of the plasticity ranks.",
          *_reading(res, summary),
          ""]
    L += ["![penetration vs load](balltest_penetration.png)", "",
          "![loading and unloading](balltest_unloading.png)", ""]
    return "\n".join(L)


def _reading(res: dict, summary: dict) -> list:
    """The generated reading of a run's table: the mechanism behind each
    bed's plasticity, with this run's numbers."""
    words = ["low", "average", "high"]
    L = []
    r3 = res.get("agglomerate_3")
    if r3 is not None:
        held = [q for q in r3["rows"] if q["regime"] != "sinking"]
        el = [q for q in held if q["regime"] == "elastic"]
        pl = [q for q in held if q["regime"] == "plastic"]
        none0 = all(q["compacted"][0] == 0 for q in r3["rows"])
        line = ("- The two-minimum bed (Fig. 3) settles in its loose state "
                + ("(no pair compressed before loading: its own weight stays below the "
                   "barrier between the wells)" if none0 else "(some pairs compressed "
                   "already by its own weight)") + ". ")
        if el:
            m = max(q["compacted"][1] for q in el)
            line += (f"At its {len(el)} elastic loads the ball compresses "
                     + ("no pair. " if m == 0 else f"{m} pairs at most. "))
        if pl:
            line += (f"At its {len(pl)} plastic loads it pushes {min(q['compacted'][1] for q in pl)}"
                     f"–{max(q['compacted'][1] for q in pl)} pairs over the barrier into the "
                     f"deeper well, and {min(q['compacted'][2] for q in pl)}–"
                     f"{max(q['compacted'][2] for q in pl)} are still there after unloading: "
                     "the compressed grains are the more cohesive, so the dent stays (the "
                     "paper's \"once compressed, the grains offer a higher cohesion\"). The "
                     "barrier is k·gap/4 (gap the distance between the two states): the "
                     "smaller the gap, the more fragile the agglomerate.")
        L.append(line)
    if "agglomerate_2b" in summary and "agglomerate_2c" in summary:
        b, c = summary["agglomerate_2b"], summary["agglomerate_2c"]
        held = [q for q in res["agglomerate_2c"]["rows"] if q["regime"] != "sinking"]
        n_el = sum(q["regime"] == "elastic" for q in held)
        L.append(
            "- The one-cohesion bed (Fig. 2b) is a crystal (the paper's \"like atoms in a "
            "crystal\"): a rigid network of bonds, elastic until it breaks, then plastic over "
            f"one narrow band of loads before the ball goes through (mean plasticity "
            f"{b['plasticity_mean']:.2f}). The mixed bed (Fig. 2c) is a random packing of "
            "two sizes; with the sand's stiction at its contacts, soft contacts and long "
            f"bonds it springs back at {n_el} of the {len(held)} loads it carries (mean "
            f"plasticity {c['plasticity_mean']:.2f},"
            f" measured {words[c['plasticity_rank']]}, paper low), but every random "
            "packing keeps some small dents where grains slipped, and its numbers depend "
            "on the pour (the seed), where the crystal's do not.")
    return L


def _markers(block: str):
    return (f"<!-- begin {block}: generated by mjsoil balltest, edit outside the markers -->",
            f"<!-- end {block} -->")


#: the title a new ``agglomerates.md`` starts with
TITLE = "# Particle agglomerates (paper §4)"


def update_doc(path, block: str, text: str) -> None:
    """Write ``text`` into the file ``path`` between the markers of ``block``
    (e.g. ``"balltest 2D"``): replaces what was between them, appends the
    marked block at the end if the file has none, creates the file (with
    :data:`TITLE`) if missing. Nothing outside the markers changes."""
    import pathlib
    path = pathlib.Path(path)
    begin, end = _markers(block)
    new = f"{begin}\n{text.rstrip()}\n{end}"
    old = path.read_text() if path.exists() else f"{TITLE}\n"
    a, b = old.find(begin), old.find(end)
    if a >= 0 and b > a:
        out = old[:a] + new + old[b + len(end):]
    elif a >= 0 or b >= 0:
        raise ValueError(f"{path}: the markers of {block!r} are broken (one without the "
                         f"other, or in the wrong order); fix them by hand")
    else:
        out = old.rstrip("\n") + "\n\n" + new + "\n"
    path.write_text(out)


def write_outputs(res: dict, folder, dims: int = 2) -> list:
    """The JSON, the plots and the report block of a run into ``folder``;
    returns the files written."""
    import json
    import pathlib
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    pre = "balltest" if dims == 2 else "balltest3d"
    summary = summarize(res)
    js = folder / f"{pre}.json"
    js.write_text(json.dumps(jsonable(dict(dims=dims, results=res, summary=summary)), indent=1))
    files = [js, *plot(res, folder, dims)]
    md = folder / "agglomerates.md"
    update_doc(md, f"balltest {dims}D", markdown(res, summary, dims))
    return [*files, md]


def jsonable(obj):
    """``obj`` with every non-finite float (no dent when sunk, no sinking load)
    as None, so that the JSON is standard."""
    if isinstance(obj, dict):
        return {k: jsonable(x) for k, x in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(x) for x in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj
