"""Command line: ``mjsoil <command> ...`` (or ``python -m mjsoil``).

Commands:

``rollout``
    a rover driven on the soil for some seconds, headless; writes
    ``metrics.json``, ``rut_depth.png``, ``rut_section.png`` and
    ``rollout.mp4`` (see :mod:`mjsoil.tools.rollout`).
``plate``
    the soil alone: simulated plate-sinkage tests at two plate sizes against
    Bekker's ``p = (k_c/b + k_phi) z^n``; writes ``plate.png`` and ``plate.json``.
``presets``
    the table of soil presets (Bekker n, k_c, k_phi, cohesion, friction angle,
    source).
``modes``
    the modal analysis of a refinement surface (paper §7.2c,
    :mod:`mjsoil.surface.modes`): a table of its modes; with ``--out``,
    writes ``modes.png``.
``study``
    a sweep over vehicle designs, controls, soils and obstacles from a study
    file, run on Ray; writes ``results.csv`` (resumable), ``success_map.png``
    and ``energy.png`` (see :mod:`mjsoil.tools.study`).
``balltest``
    the ball experiment on the particle agglomerates (paper §4.2,
    :mod:`mjsoil.tools.balltest`): a MuJoCo ball of increasing load on each
    agglomerate, on 2D or (``--dims 3``) 3D beds; writes ``balltest.json``,
    ``balltest_penetration.png``, ``balltest_unloading.png`` (``balltest3d_*``
    in 3D) and its own marked block of ``agglomerates.md`` (the text around
    the block is kept); ``--video``: an mp4 and a still of each regime.
``tradeoff``
    speed against error (:mod:`mjsoil.tools.tradeoff`): four scenes swept
    over cell, physics step, substeps, margin, dtype and refinement; writes
    ``speed_vs_error.md``, ``tradeoff_*.png``, ``tradeoff_runs.json`` and the
    accuracy table that ``attach(accuracy=)`` reads.
``bank``
    the marsokhod up a sand bank whose edge is an agglomerate patch (the
    hybrid soil, :mod:`mjsoil.tools.bank`), or all carpet, or all grains;
    writes ``metrics.json``, ``bank.mp4`` and ``bank.png`` per variant and
    ``bank_table.md`` (the variants side by side).

``validate``
    the validation battery (:mod:`mjsoil.validation`): each suite run per
    preset through real MuJoCo rigs against terramechanics references;
    writes ``validation.md`` (tables, pass/fail, plots) and its PNGs into
    ``--out`` (default ``docs``); exit 1 if any check fails.

``--out`` is always a folder (created if missing); the files go into it
under fixed names, and each file written is printed as ``wrote PATH``.

Exit status: 0 on success, 2 on a bad command line or an unknown name (the
message lists the valid ones), 1 when a simulation fails.

Subcommands register ``func`` with ``set_defaults``; ``func(args)`` returns
the exit status (None for 0).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

__all__ = ["main", "build_parser"]


def _err(prog: str, msg: str) -> int:
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return 2


def _wrote(paths) -> None:
    """The files a command wrote, one ``wrote PATH`` line each."""
    for path in paths:
        print(f"wrote {path}")


# ------------------------------------------------------------------ validate
def _cmd_validate(args) -> int:
    from ..soil import presets
    from ..validation import SUITES
    from ..validation.report import validate

    prog = "mjsoil validate"
    names = [n for n in presets.names()] if args.presets is None else \
        [n.strip() for n in args.presets.split(",") if n.strip()]
    for n in names:
        if n not in presets.names():
            return _err(prog, f"unknown preset {n!r}; valid: {', '.join(presets.names())}")
    suites = list(SUITES) if args.suites is None else \
        [s.strip() for s in args.suites.split(",") if s.strip()]
    for s in suites:
        if s not in SUITES:
            return _err(prog, f"unknown suite {s!r}; valid: {', '.join(SUITES)}")
    if not names or not suites:
        return _err(prog, "--presets and --suites need at least one name each")

    def progress(msg):
        print(msg, file=sys.stderr, flush=True)

    checks, paths, missing = validate(names, suites, quick=args.quick, out=args.out,
                                      progress=progress)
    counted = [c for c in checks if c.tol != float("inf")]
    fails = [c for c in counted if not c.passed]
    for c in fails:
        print(f"FAIL {c.group} | {c.preset} | {c.case} | {c.metric}: sim {c.sim:.4g}, "
              f"ref {c.ref:.4g}", file=sys.stderr)
    if missing:
        print(f"not available: {', '.join(missing)}")
    print(f"{len(counted) - len(fails)} passed, {len(fails)} failed")
    _wrote(paths)
    return 1 if fails else 0


# ---------------------------------------------------------------------- bank
def _cmd_bank(args) -> int:
    from . import bank

    paths, rows = [], []
    for variant in args.variant:
        out = pathlib.Path(args.out) / variant
        try:
            m = bank.run_bank(variant, seconds=args.seconds, out=out, video=not args.no_video,
                              fps=args.fps, width=args.width, height=args.height)
        except ValueError as e:
            return _err("mjsoil bank", str(e))
        except RuntimeError as e:              # e.g. no OpenGL context for the video
            print(f"mjsoil bank: error: {e}", file=sys.stderr)
            return 1
        broke = m.get("edge_grains_moved_over_one_diameter")
        print(f"{variant}: {m['sim_s']:.2f} s simulated, climbed={m['climbed']} "
              f"(at {m['climb_time_s']} s), x {m['x_start']:.3f} -> {m['x_end']:.3f} m, slip "
              f"{m['slip_mean'] if m['slip_mean'] is None else round(m['slip_mean'], 3)}, "
              f"wall/sim {m['wall_over_sim']:.2f}, thread CPU/sim {m['cpu_over_sim']:.2f}"
              + (f", edge grains moved > 1 d: {broke}/{m['edge_grains']}" if broke is not None
                 else "") + (f"; ERROR {m['error']}" if m["error"] else ""))
        paths += [out / "metrics.json"] + ([out / "bank.mp4", out / "bank.png"]
                                           if not args.no_video else [])
        rows.append(m)
    tab = pathlib.Path(args.out) / "bank_table.md"
    tab.write_text(bank.table(rows))
    print(bank.table(rows), end="")
    _wrote(paths + [tab])
    return 0


# ------------------------------------------------------------------- rollout
def _cmd_rollout(args) -> int:
    from . import rollout
    from ..soil.carpet import SoilDivergenceError

    try:
        m = rollout.run_rollout(
            rover=args.rover, soil=args.soil, terrain=args.terrain, drive=args.drive,
            seconds=args.seconds, out=args.out, cell=args.cell, video=not args.no_video,
            fps=args.fps, width=args.width, height=args.height, grousers=args.grousers,
            tires=args.tires, seed=args.seed, progress=not args.quiet, refinement=args.refinement)
    except ValueError as e:
        return _err("mjsoil rollout", str(e))
    except SoilDivergenceError as e:
        print(f"mjsoil rollout: simulation failed: {e}", file=sys.stderr)
        return 1
    except RuntimeError as e:              # e.g. no OpenGL context for the video
        print(f"mjsoil rollout: error: {e}", file=sys.stderr)
        return 1
    out = pathlib.Path(args.out)
    slip = m.get("slip_mean")
    print(f"{m['rover']} on {m['soil']} ({m['terrain']}), {m['drive']}, {m['sim_s']:.2f} s "
          f"simulated in {m['wall_s']:.1f} s wall; real-time factor (wall / sim) "
          f"{m['real_time_factor']:.2f} for the physics, {m['real_time_factor_total']:.2f} "
          f"with recording{' and video' if m.get('video') else ''}")
    print(f"  distance {m['distance_m']:.3f} m, mean speed {m['mean_speed_mps']:.3f} m/s, "
          f"slip {'n/a' if slip is None else f'{slip:.3f}'}, sinkage {m['sinkage_mean_m'] * 1e3:.1f} mm "
          f"(max {m['sinkage_max_m'] * 1e3:.1f} mm), drive energy {round(m['drive_energy_J']):d} J")
    if m.get("stopped_early"):
        print(f"  stopped early: {m['stopped_early']}")
    _wrote(out / f for f in m["files"])
    return 0


# --------------------------------------------------------------------- plate
def _bekker_curve(bk, b, z):
    import numpy as np
    return (bk.k_c / b + bk.k_phi) * np.power(np.maximum(z, 0.0), bk.n)


def _cmd_plate(args) -> int:
    import numpy as np
    from ..soil import presets
    from ..soil.plate import plate_test

    try:
        params = presets.get(args.soil)
    except ValueError as e:
        return _err("mjsoil plate", str(e))
    widths = args.widths
    if len(widths) != 2 or any(not (b > 0) for b in widths):
        return _err("mjsoil plate", f"--widths needs two sizes > 0 m, got {widths}")
    bk = presets.bekker(args.soil)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7.0, 4.5), dpi=110)
    ax = fig.subplots()
    res = dict(soil=params.name, shape=args.shape, cell=args.cell, z_max=args.z_max,
               speed=args.speed, source=bk.source if bk else None, plates=[])
    try:
        for k, b in enumerate(widths):
            c = plate_test(params, b, shape=args.shape, cell=args.cell, z_max=args.z_max,
                           speed=args.speed)
            entry = dict(b=b, z_m=c.z.tolist(), p_sim_Pa=c.p.tolist())
            ax.plot(c.z * 1e3, c.p / 1e3, "o-", ms=3, color=f"C{k}", label=f"simulated, b = {b:g} m")
            if bk is not None:
                pb = _bekker_curve(bk, b, c.z)
                zz = np.linspace(0.0, args.z_max, 200)
                ax.plot(zz * 1e3, _bekker_curve(bk, b, zz) / 1e3, "--", color=f"C{k}",
                        label=f"Bekker, b = {b:g} m")
                sel = c.z > 0.2 * args.z_max
                err = float(np.sqrt(np.mean(((c.p[sel] - pb[sel]) / pb[sel]) ** 2))) if sel.any() else None
                entry.update(p_bekker_Pa=pb.tolist(), rms_relative_error=err)
            res["plates"].append(entry)
    except ValueError as e:
        return _err("mjsoil plate", str(e))
    ax.set_xlabel("sinkage z [mm]")
    ax.set_ylabel("pressure p [kPa]")
    size = "radius" if args.shape == "disc" else "width"
    ax.set_title(f"plate sinkage test, {params.name} ({args.shape}, b = plate {size})", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "plate.png")
    (out / "plate.json").write_text(json.dumps(res, indent=2) + "\n")
    for e in res["plates"]:
        tail = f", rms error vs Bekker {e['rms_relative_error']:.1%}" \
            if e.get("rms_relative_error") is not None else ""
        print(f"b = {e['b']:g} m: p = {e['p_sim_Pa'][-1] / 1e3:.1f} kPa at z = "
              f"{e['z_m'][-1] * 1e3:.1f} mm{tail}")
    _wrote([out / "plate.png", out / "plate.json"])
    return 0


# ------------------------------------------------------------------- presets
def preset_rows():
    """(name, n, k_c, k_phi, c, phi, source) of every preset, SI units."""
    from ..soil import presets
    rows = []
    for name in presets.names():
        bk = presets.bekker(name)
        if bk is not None:
            rows.append((name, bk.n, bk.k_c, bk.k_phi, bk.cohesion, bk.friction_angle, bk.source))
        else:
            p = presets.get(name)
            rows.append((name, None, None, None, p.cohesion, p.friction_angle,
                         f"paper §4.2 pulverulent soil: exponential hardening "
                         f"p = {p.p0 / 1e3:g} kPa (exp(z/{p.s0:g} m) - 1), no Bekker fit"))
    return rows


def _cmd_presets(args) -> int:
    from ..soil import presets
    rows = preset_rows()
    if args.json:
        keys = ("name", "n", "k_c", "k_phi", "cohesion", "friction_angle", "source")
        print(json.dumps([dict(zip(keys, r)) for r in rows], indent=2))
        return 0

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    head = ("name", "n", "k_c [kN/m^(n+1)]", "k_phi [kN/m^(n+2)]", "c [kPa]", "phi [deg]", "source")
    table = [(r[0], f(r[1], ".2f"), f(None if r[2] is None else r[2] / 1e3, ".2f"),
              f(None if r[3] is None else r[3] / 1e3, ".1f"), f(r[4] / 1e3, ".2f"),
              f(r[5], ".1f"), r[6]) for r in rows]
    w = [max(len(str(x[i])) for x in table + [head]) for i in range(6)]
    line = lambda r: "  ".join(str(r[i]).ljust(w[i]) if i == 0 else str(r[i]).rjust(w[i])
                               for i in range(6)) + "  " + str(r[6])
    print(line(head))
    for r in table:
        print(line(r))
    print("aliases: " + ", ".join(f"{a} -> {t}" for a, t in presets.ALIASES.items()))
    return 0


# --------------------------------------------------------------------- modes
def _cmd_modes(args) -> int:
    import math
    import numpy as np
    from .. import _validate as v
    from ..surface.modes import plot_modes
    from ..surface.refinement import RefinementParams, default_mass, stable_dt
    from ..surface.spectrum import _shape, analyse

    try:
        params = RefinementParams(k_g=args.kg, z_g=args.zg, k_p=args.kp, z_p=args.zp,
                                  k_c=args.kc, z_c=args.zc)
        shape = _shape((args.n, args.m))
        dt = 1.0 / v.positive("rate", args.rate, "Hz")
        mass = default_mass(params, shape) if args.mass is None else args.mass
        a = analyse(shape, params, mass)
    except ValueError as e:
        return _err("mjsoil modes", str(e))
    n, m = shape
    bound = stable_dt(params, mass, shape)
    # substeps that keep the explicit scheme 10 % inside its stability bound
    nsub = max(1, math.ceil(dt / (0.9 * bound) - 1e-12))
    h = dt / nsub
    print(f"refinement surface {n} x {m} masses, m = {mass:.6g} kg; "
          f"k_g={params.k_g:g} z_g={params.z_g:g} k_p={params.k_p:g} z_p={params.z_p:g} "
          f"(N/m, N s/m); lambda in [0, {a.lam_max:.6g}]")
    print(f"zeta: continuous; zeta@h: as integrated with substep h = {h * 1e3:.4g} ms")
    print(a.table(args.rows, dt=h))
    over = a.zeta >= 1.0
    print(f"over-damped or critical modes: {int(over.sum())} of {n * m}; "
          f"highest mode zeta = {a.zeta.flat[np.argmax(a.lam)]:.4g} "
          f"(as integrated: {a.discrete_zeta(h).flat[np.argmax(a.lam)]:.4g})")
    print(f"stability bound without contacts {a.stable_dt() * 1e3:.4g} ms, with contacts "
          f"above and below {bound * 1e3:.4g} ms; substeps at {args.rate:g} Hz: {nsub}")
    if args.out is not None:
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        _wrote([plot_modes(shape, params, mass, out / "modes.png", dt=h)])
    return 0


# ------------------------------------------------------------------ balltest
def _cmd_balltest(args) -> int:
    import numpy as np
    from . import balltest
    from .. import _validate as v
    from ..grains.presets import names
    from ..soil.carpet import SoilDivergenceError

    try:
        presets = [v.choice("agglomerate", p, balltest.AGGLOMERATES) for p in args.presets]
        loads = None if args.loads is None else \
            [v.positive("load", f, "N") for f in args.loads]
    except ValueError as e:
        return _err("mjsoil balltest", f"{e} (grain presets: {', '.join(names())})")

    def progress(p, row):
        print(f"{p}: load {row['load']:.3g} N  penetration {row['penetration'] * 1e3:.2f} mm  "
              f"dent {row['residual'] * 1e3:.2f} mm  recovery {row['recovery']:.2f}  "
              f"{row['regime']}", flush=True)
    out = pathlib.Path(args.out)
    try:
        if args.video:
            from . import balltest_video
            _wrote(balltest_video.regime_videos(out, seed=args.seed))
            return 0
        res = balltest.run(loads=None if loads is None else np.array(loads),
                           presets=presets, seed=args.seed, progress=progress, dims=args.dims)
        _wrote(balltest.write_outputs(res, out, args.dims))
    except SoilDivergenceError as e:
        print(f"mjsoil balltest: simulation failed: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        return _err("mjsoil balltest", str(e))
    return 0


# --------------------------------------------------------------------- study
def _cmd_study(args) -> int:
    from . import study
    try:
        spec = study.load(args.file)
        if args.workers is not None and args.workers < 1:
            raise ValueError(f"--workers = {args.workers} is invalid: at least 1")
    except (OSError, ValueError) as e:
        return _err("mjsoil study", str(e))
    out = pathlib.Path(args.out or f"out/study/{spec.name}")
    try:
        rows = study.run_study(spec, out, address=args.address, workers=args.workers)
    except ValueError as e:
        return _err("mjsoil study", str(e))
    ok = sum(r["success"] == "True" for r in rows)
    print(f"{spec.name}: {len(rows)} runs, {ok} reached the goal")
    _wrote([out / "results.csv", *(out / f for f in ("success_map.png", "energy.png")
                                    if (out / f).exists())])
    return 0


def _cmd_tradeoff(args) -> int:
    from . import tradeoff
    scenes = tuple(x.strip() for x in args.scenes.split(",")) if args.scenes else tradeoff.SCENES
    if args.workers < 1:
        return _err("mjsoil tradeoff", f"--workers = {args.workers} is invalid: at least 1")
    try:
        paths = tradeoff.main(out=args.out, scenes=scenes, quick=args.quick,
                              workers=args.workers, rerender=args.rerender)
    except ValueError as e:
        return _err("mjsoil tradeoff", str(e))
    _wrote(paths)
    return 0


# -------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    from ..surface.spectrum import PAPER_RATE, PAPER_SHAPE
    p = argparse.ArgumentParser(prog="mjsoil", description=(
        "Loose soil that remembers, for MuJoCo: a plastic-carpet soil co-simulated "
        "with rigid rovers."))
    p.add_argument("--version", action="version", version=f"mjsoil {__version__}")
    sub = p.add_subparsers(dest="command", metavar="command")
    sub.required = True

    r = sub.add_parser("rollout", help="drive a rover on the soil, headless; write metrics, "
                                       "rut pictures and a video",
                       description="Drive a rover on the soil and write metrics.json, "
                                   "rut_depth.png, rut_section.png and rollout.mp4 into --out.")
    r.add_argument("--rover", default="rover4",
                   help="rover4, marsokhod, climber2d, or an MJCF file (default rover4)")
    r.add_argument("--soil", default="dry_sand", help="soil preset (see `mjsoil presets`)")
    r.add_argument("--terrain", default="flat",
                   help="flat, slope:15, step:0.1, ridges:0.05, bumps:0.05, random[:seed] ...")
    r.add_argument("--drive", default="constant_drive",
                   help="controller: constant_drive, brake, full_torque, spin_in_place, "
                        "wheels_only, peristaltic")
    r.add_argument("--seconds", type=float, default=10.0, help="simulated time [s] (default 10)")
    r.add_argument("--out", default="out", metavar="FOLDER",
                   help="output folder, created if missing: metrics.json, rut_depth.png, "
                        "rut_section.png, rollout.mp4 (default out)")
    r.add_argument("--cell", type=float, default=0.02, help="soil cell size [m] (default 0.02)")
    r.add_argument("--no-video", action="store_true", help="skip rollout.mp4")
    r.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    r.add_argument("--width", type=int, default=640, help="video width [px] (default 640)")
    r.add_argument("--height", type=int, default=480, help="video height [px] (default 480)")
    r.add_argument("--grousers", action="store_true", help="add grousers to the wheels")
    r.add_argument("--tires", default="rigid", choices=("rigid", "deformable"),
                   help="rigid or deformable tyres (default rigid)")
    r.add_argument("--seed", type=int, default=0, help="random seed (numpy, terrain random)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--refinement", type=int, default=0, metavar="F",
                   help="add the paper's refinement surface with F masses per carpet cell "
                        "along each axis, rendered instead of the carpet (default 0: off)")
    r.set_defaults(func=_cmd_rollout)

    pl = sub.add_parser("plate", help="soil-only plate sinkage test vs Bekker",
                        description="Simulated plate sinkage tests at two plate sizes, "
                                    "against Bekker's p = (k_c/b + k_phi) z^n; writes "
                                    "plate.png and plate.json into --out.")
    pl.add_argument("--soil", default="dry_sand", help="soil preset (default dry_sand)")
    pl.add_argument("--widths", type=float, nargs=2, default=(0.05, 0.10), metavar="B",
                    help="two plate sizes [m]: disc radius or strip width (default 0.05 0.10)")
    pl.add_argument("--shape", default="disc", choices=("disc", "strip"))
    pl.add_argument("--cell", type=float, default=0.01, help="soil cell [m] (default 0.01)")
    pl.add_argument("--z-max", type=float, default=0.05, help="final sinkage [m] (default 0.05)")
    pl.add_argument("--speed", type=float, default=0.01, help="plate speed [m/s] (default 0.01)")
    pl.add_argument("--out", default="out/plate", metavar="FOLDER",
                    help="output folder, created if missing: plate.png, plate.json "
                         "(default out/plate)")
    pl.set_defaults(func=_cmd_plate)

    ps = sub.add_parser("presets", help="print the soil preset table",
                        description="The soil presets: Bekker n, k_c, k_phi, cohesion c, "
                                    "friction angle phi, and the data source.")
    ps.add_argument("--json", action="store_true", help="as JSON (SI units)")
    ps.set_defaults(func=_cmd_presets)

    mo = sub.add_parser("modes", help="modal analysis of a refinement surface (paper §7.2c)",
                        description="The modes of a refinement surface (paper §7.2c): "
                                    "damping ratio, time constants and stability as "
                                    "integrated at --rate; with --out, writes modes.png "
                                    "into that folder.")
    mo.add_argument("--n", type=int, default=PAPER_SHAPE[0], help="rows (1 for a chain)")
    mo.add_argument("--m", type=int, default=PAPER_SHAPE[1], help="columns")
    mo.add_argument("--kp", type=float, default=3.0, help="neighbour stiffness k_p [N/m]")
    mo.add_argument("--zp", type=float, default=0.05, help="neighbour viscosity z_p [N s/m]")
    mo.add_argument("--kg", type=float, default=0.0, help="ground stiffness k_g [N/m]")
    mo.add_argument("--zg", type=float, default=0.01, help="ground viscosity z_g [N s/m]")
    mo.add_argument("--kc", type=float, default=1.0, help="contact stiffness k_c [N/m]")
    mo.add_argument("--zc", type=float, default=0.01, help="contact viscosity z_c [N s/m]")
    mo.add_argument("--mass", type=float, default=None,
                    help="mass of each refinement mass [kg] (default: the highest mode "
                         "critically damped as run at --rate)")
    mo.add_argument("--rate", type=float, default=PAPER_RATE, help="sampling rate [Hz]")
    mo.add_argument("--rows", type=int, default=8, help="modes to list")
    mo.add_argument("--out", default=None, metavar="FOLDER",
                    help="output folder, created if missing: modes.png (default: no plot)")
    mo.set_defaults(func=_cmd_modes)

    bk = sub.add_parser("bank", help="the marsokhod climbs a sand bank whose edge is an "
                                     "agglomerate patch (the hybrid soil)",
                        description="The marsokhod at full throttle up a 12 cm bank on the "
                                    "hybrid soil (carpet + an agglomerate patch at the bank's "
                                    "edge), all carpet or all grains; writes metrics.json, "
                                    "bank.mp4 and bank.png into --out/VARIANT and the "
                                    "variants' table, bank_table.md, into --out.")
    bk.add_argument("--variant", nargs="+", default=["hybrid"],
                    choices=["hybrid", "carpet", "grains"], help="soil(s) (default hybrid)")
    bk.add_argument("--seconds", type=float, default=6.0, help="simulated time [s]")
    bk.add_argument("--out", default="out/bank", metavar="FOLDER",
                    help="output folder, created if missing (default out/bank)")
    bk.add_argument("--no-video", action="store_true", help="skip bank.mp4 and bank.png")
    bk.add_argument("--fps", type=float, default=30.0, help="video frame rate [1/s]")
    bk.add_argument("--width", type=int, default=640, help="video width [px]")
    bk.add_argument("--height", type=int, default=480, help="video height [px]")
    bk.set_defaults(func=_cmd_bank)

    bt = sub.add_parser("balltest", help="the ball experiment on the particle agglomerates "
                                         "(paper §4.2)",
                        description="A MuJoCo ball of increasing load on each agglomerate: "
                                    "penetration, dent after unloading, regime; writes "
                                    "balltest.json, balltest_penetration.png, "
                                    "balltest_unloading.png (balltest3d_* with --dims 3) and "
                                    "its block of agglomerates.md into --out.")
    bt.add_argument("--out", default="out/balltest", metavar="FOLDER",
                    help="output folder, created if missing (default out/balltest)")
    bt.add_argument("--loads", type=float, nargs="+", default=None, metavar="N",
                    help="loads on the ball [N] (default 13 from 0.01 to 2 in 2D, 5 from "
                         "0.3 to 30 in 3D, log-spaced)")
    bt.add_argument("--presets", nargs="+", default=["agglomerate_2b", "agglomerate_2c",
                                                     "agglomerate_3"], metavar="NAME",
                    help="agglomerates to test (default all three)")
    bt.add_argument("--seed", type=int, default=0, help="seed of the beds' grain mix")
    bt.add_argument("--dims", type=int, choices=(2, 3), default=2,
                    help="2D beds (a slab, default) or 3D beds; each writes its own block of "
                         "agglomerates.md (the text outside the blocks is kept)")
    bt.add_argument("--video", action="store_true",
                    help="instead: one short mp4 of each regime (elastic, plastic, sinking) "
                         "and a still PNG of each, into --out")
    bt.set_defaults(func=_cmd_balltest)

    st = sub.add_parser("study", help="a sweep over designs, controls, soils and obstacles, "
                                      "on Ray (paper §5.3)",
                        description="Run every combination of a study file's grid (TOML or "
                                    "YAML, see mjsoil.tools.study) as Ray tasks; append each "
                                    "run to results.csv in --out (a rerun resumes), then draw "
                                    "success_map.png and energy.png.")
    st.add_argument("file", help="the study file (.toml, .yaml)")
    st.add_argument("--out", default=None, metavar="FOLDER",
                    help="output folder, created if missing (default out/study/<name>)")
    st.add_argument("--address", default=None,
                    help="a Ray cluster to run on (e.g. auto or ray://HEAD:10001); default: "
                         "a local Ray on this machine")
    st.add_argument("--workers", type=int, default=None,
                    help="CPUs of the local Ray (default: all cores)")
    st.set_defaults(func=_cmd_study)

    tr = sub.add_parser("tradeoff", help="speed against error: sweep cell, step, substeps, "
                                         "margin, dtype, refinement on four scenes",
                        description="Run the scenes of mjsoil.tools.tradeoff over the settings "
                                    "sweep; write speed_vs_error.md, Pareto PNGs and "
                                    "tradeoff_runs.json into --out, and the accuracy table "
                                    "attach(accuracy=) reads (a --quick run writes it into "
                                    "--out only).")
    tr.add_argument("--quick", action="store_true", help="short runs, coarse cells only")
    tr.add_argument("--scenes", default=None, metavar="A,B",
                    help="comma-separated scenes (default wheel,rover,climb,paper)")
    tr.add_argument("--workers", type=int, default=1,
                    help="Ray workers (default 1: serial, in this process)")
    tr.add_argument("--rerender", action="store_true",
                    help="no new runs: the report again from --out's tradeoff_runs.json")
    tr.add_argument("--out", default="docs", metavar="FOLDER",
                    help="output folder, created if missing (default docs)")
    tr.set_defaults(func=_cmd_tradeoff)

    va = sub.add_parser("validate", help="the validation battery against terramechanics; "
                                         "write validation.md and plots",
                        description="Run the validation suites (static, wheel, feet, "
                                    "bulldozing, slope; those not yet available are listed) "
                                    "per preset through real MuJoCo rigs; write validation.md "
                                    "and one PNG per plot into --out. Exit 1 if a check fails.")
    va.add_argument("--presets", default=None, metavar="A,B",
                    help="comma-separated presets (default all)")
    va.add_argument("--suites", default=None, metavar="A,B",
                    help="comma-separated suites (default all)")
    va.add_argument("--quick", action="store_true", help="a small subset of each suite")
    va.add_argument("--out", default="docs", metavar="FOLDER",
                    help="output folder, created if missing (default docs)")
    va.set_defaults(func=_cmd_validate)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_usage(sys.stderr)
        return 2
    try:
        rc = func(args)
    except KeyboardInterrupt:
        print("mjsoil: interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)


if __name__ == "__main__":
    sys.exit(main())
