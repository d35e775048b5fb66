"""Settings for an asked accuracy, from the measured speed-against-error
table (issue #12 item 2): ``attach(..., accuracy=0.05)``.

The table (``accuracy_table.json`` beside this module) is written by
``mjsoil tradeoff`` (:mod:`mjsoil.tools.tradeoff`) from real runs of its
scenes (a driven wheel at 20 % slip, rover4, the marsokhod climb, the paper's
scene). It is dimensionless so that it carries to other bodies:

- the cell enters as ``cell / L``, with ``L`` the radius of the smallest
  round soil geom (the wheel radius; boxes count with their larger
  horizontal half-size): the contact patch of a wheel grows with its radius,
  and the soil resolves the patch with ``L / cell`` masses;
- the physics step as ``dt / sqrt(L / g)`` (the wheel's own pendulum time);
- soil substeps as a multiple of the stability bound's count (never fewer);
- the active-domain margin in cells.

Each entry's error is the largest relative error over the scene's metrics
(sinkage, slip, drawbar pull per load, distance, rut profiles) against the
scene's converged reference (its finest cell). The expected error of a
choice is the sum of the cell's error, the reference's own uncertainty (the
table's ``floor``: its difference to the next finer cell, the triangle
inequality against the exact solution) and the measured own effects of step,
substeps and margin (a conservative bound: the errors may cancel, they are
not allowed to).
"""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np

#: the measured table, written by ``mjsoil tradeoff``
TABLE_PATH = pathlib.Path(__file__).with_name("accuracy_table.json")
#: share of the asked accuracy each of step, substeps and margin may spend
SHARE = 0.2
#: MuJoCo geom types
_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = 2, 3, 4, 5, 6

_cache: dict = {}


def load_table(path=None) -> dict:
    """The accuracy table (a dict, see :mod:`mjsoil.tools.tradeoff`)."""
    p = pathlib.Path(path) if path is not None else TABLE_PATH
    key = str(p)
    if key not in _cache:
        if not p.is_file():
            raise ValueError(f"accuracy= needs the measured table {p}, which is missing: "
                             f"run `python -m mjsoil tradeoff --out docs` to measure it")
        _cache[key] = json.loads(p.read_text())
    return _cache[key]


def length_scale(model, geom_ids) -> float:
    """[m] the scene's body length ``L``: the radius of the smallest round soil
    geom (sphere, capsule, cylinder, ellipsoid: its first size); without one,
    the smallest box's larger horizontal half-size."""
    ids = np.asarray(geom_ids, dtype=int)
    t = model.geom_type[ids]
    s = model.geom_size[ids]
    round_ = np.isin(t, (_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER))
    if round_.any():
        return float(s[round_, 0].min())
    box = t == _BOX
    if box.any():
        return float(np.max(s[box, :2], axis=1).min())
    return float(model.geom_rbound[ids].min())


def _monotone(x, e):
    """Points sorted by x with the error made non-decreasing in x (a coarser
    setting is never credited with less error than a finer one measured)."""
    o = np.argsort(x)
    x, e = np.asarray(x, float)[o], np.asarray(e, float)[o]
    return x, np.maximum.accumulate(e)


def _interp_lin(x, xs, es):
    """Error at x between measured points (linear: the reference's zero
    stays usable); None outside."""
    if x < xs[0] * (1 - 1e-9) or x > xs[-1] * (1 + 1e-9):
        return None
    return float(np.interp(x, xs, es))


def cell_error(table, x) -> float | None:
    """Envelope over the scenes of the error at ``x = cell / L`` against the
    exact solution, bounded by the triangle inequality: the measured
    difference to the reference plus the reference's own uncertainty (the
    table's floor). None when ``x`` is coarser than every scene measured."""
    e = _measured_cell_error(table, x)
    return None if e is None else e + floor(table)


def _measured_cell_error(table, x) -> float | None:
    worst, inside = 0.0, False
    for sc in table["cell"].values():
        xs, es = _monotone([p["x"] for p in sc], [p["error"] for p in sc])
        if x <= xs[0]:
            inside = True        # finer than this scene's finest: its floor
            worst = max(worst, float(es[0]))
            continue
        e = _interp_lin(x, xs, es)
        if e is not None:
            inside = True
            worst = max(worst, e)
    return worst if inside else None


def _factor_pick(rows, budget, default):
    """The cheapest (first listed: rows go from cheap to dear) value whose
    measured own effect fits the budget, and that effect; the default when
    none does (its effect reported)."""
    for r in rows:
        if r["effect"] <= budget:
            return r["value"], float(r["effect"])
    d = [r for r in rows if r["value"] == default]
    return default, float(d[0]["effect"]) if d else float("nan")


def _tau_max(steps, budget):
    """The coarsest dimensionless step below which every scene measured
    stays within ``budget`` (None: not even the finest)."""
    tau_max = None
    for r in sorted(steps, key=lambda r: r["value"]):
        if r["effect"] > budget:
            break
        tau_max = r["value"]
    return tau_max


def max_step(accuracy, model, geom_ids, table=None) -> float | None:
    """[s] the coarsest physics step the table allows for ``accuracy`` on
    this model's soil geoms (None: none measured is fine enough). For a
    caller that owns its model (the env) and may set ``model.opt.timestep``."""
    tab = table if table is not None else load_table()
    L = length_scale(model, geom_ids)
    g = float(np.linalg.norm(model.opt.gravity)) or 9.81
    t = _tau_max(tab["dt"], SHARE * float(accuracy))
    return None if t is None else t * math.sqrt(L / g)


def floor(table) -> float:
    """The finest error the table can promise: the converged references'
    own uncertainty (their difference to the next finer-than-default cell)."""
    return float(table["floor"])


def choose(accuracy, model, geom_ids, *, cell=None, margin_cells=None, table=None) -> dict:
    """The settings for ``accuracy`` (relative error, 0 < a <= 1) on this
    model's soil geoms. ``cell``/``margin_cells``: the user's own (kept,
    never overridden). Returns a dict: ``cell`` [m], ``margin_cells``,
    ``substeps_factor`` (a multiple of the stability bound's count),
    ``expected_error``, ``length_scale`` [m], ``kept`` (the user's settings
    kept), ``terms`` (the error budget). A ValueError when the accuracy
    cannot be met: out of range, below the table's floor, or the model's
    physics step too coarse (the message names the step needed)."""
    tab = table if table is not None else load_table()
    lo = floor(tab)
    try:
        a = float(accuracy)
    except (TypeError, ValueError):
        raise ValueError(f"accuracy = {accuracy!r} is invalid: it must be a number in "
                         f"[{lo:.3g}, 1] (relative error)") from None
    if not (math.isfinite(a) and lo <= a <= 1.0):
        raise ValueError(f"accuracy = {accuracy!r} is invalid: valid range [{lo:.3g}, 1] "
                         f"(relative error; {lo:.3g} is the measured uncertainty of the "
                         f"converged references in {TABLE_PATH.name})")
    L = length_scale(model, geom_ids)
    g = float(np.linalg.norm(model.opt.gravity)) or 9.81
    t_ref = math.sqrt(L / g)
    budget = SHARE * a
    kept = []
    # the physics step belongs to the user's model: check it, never change it
    tau = float(model.opt.timestep) / t_ref
    steps = sorted(tab["dt"], key=lambda r: r["value"])
    tau_max = _tau_max(steps, budget)
    if tau_max is None:
        raise ValueError(f"model.opt.timestep = {model.opt.timestep:g} s: accuracy = {a:g} "
                         f"needs a physics step finer than every step measured (below "
                         f"{steps[0]['value'] * t_ref:.3g} s for this scene's L = {L:.3g} m)")
    if tau > tau_max * (1 + 1e-9):
        raise ValueError(f"model.opt.timestep = {model.opt.timestep:g} s is too coarse for "
                         f"accuracy = {a:g}: it needs a step of at most "
                         f"{tau_max * t_ref:.3g} s (dt / sqrt(L/g) <= {tau_max:.3g}, "
                         f"L = {L:.3g} m); set model.opt.timestep")
    # the step's own error: the worst measured at steps up to the first
    # measured one at or above the model's
    above = [r["value"] for r in steps if r["value"] >= tau * (1 - 1e-9)]
    top = above[0] if above else tau
    e_dt = max([r["effect"] for r in steps if r["value"] <= top * (1 + 1e-9)] or [0.0])
    # substeps and margin: the cheapest within their share of the budget;
    # when the cell then cannot fit, their finer values leave it more room
    for share in (budget, 0.25 * budget, 0.0):
        sub, e_sub = _factor_pick(sorted(tab["substeps"], key=lambda r: r["value"]), share, 1)
        if margin_cells is not None:
            margin, kept_m = margin_cells, ["margin_cells"]
            rows = [r for r in tab["margin"]
                    if list(np.atleast_1d(r["value"])) == list(np.atleast_1d(margin))]
            e_m = float(rows[0]["effect"]) if rows else float("nan")
        else:
            kept_m = []
            margin, e_m = _factor_pick(tab["margin"], share, tab["margin_default"])
        e_m_num = e_m if math.isfinite(e_m) else 0.0
        left = a - e_dt - e_sub - e_m_num
        best = _cell_pick(tab, left, cell, L)
        if best is not None:
            break
    kept = kept_m + (["cell"] if cell is not None else [])
    if best is None:
        need = e_dt + e_sub + e_m_num + float(cell_error(tab, min(
            p["x"] for sc in tab["cell"].values() for p in sc)))
        raise ValueError(f"accuracy = {a:g} is invalid for this model: with its physics step "
                         f"({model.opt.timestep:g} s, error {e_dt:.3g}) the measured settings "
                         f"reach {need:.3g} at best: valid range [{need:.3g}, 1] (a finer "
                         f"model.opt.timestep lowers it)")
    chosen, e_c = best
    if isinstance(margin, list):
        margin = tuple(margin)
    total = None if e_c is None else float(e_c + e_dt + e_sub + e_m_num)
    note = ("the user's settings are kept: " + ", ".join(kept)) if kept else ""
    if kept and (total is None or total > a):
        note += (f"; with them the expected error is {_fmt(total)}, above the asked {a:g}"
                 if total is not None else "; the user's cell is outside the measured table")
    return dict(asked=a, cell=float(chosen), margin_cells=margin, substeps_factor=int(sub),
                expected_error=total, length_scale=L, kept=kept,
                terms=dict(cell=e_c, step=float(e_dt), substeps=float(e_sub),
                           margin=None if not math.isfinite(e_m) else float(e_m)),
                note=note, table=TABLE_PATH.name)


def _fmt(x) -> str:
    return f"{x:.3g}"


def _cell_pick(tab, left, cell, L):
    """(cell [m], its error): the user's cell, or the coarsest cell whose
    envelope error fits ``left``, rounded down to two significant digits;
    None when none fits."""
    if cell is not None:
        return float(cell), cell_error(tab, float(cell) / L)
    xs = sorted({p["x"] for sc in tab["cell"].values() for p in sc})
    best = None
    # scan log-spaced between the measured points for the coarsest fit
    for x in np.exp(np.linspace(math.log(xs[0]), math.log(xs[-1]), 200)):
        e = cell_error(tab, x)
        if e is not None and e <= left:
            best = x
    if best is None:
        return None
    c = best * L
    p = 10.0 ** (math.floor(math.log10(c)) - 1)
    c = math.floor(c / p + 1e-9) * p          # finer, never coarser
    return float(c), cell_error(tab, c / L)


def set_substeps(soil, n: int) -> None:
    """Run ``soil`` (a SoilCoupling) with ``n`` soil substeps per physics
    step; never fewer than its stability bound picked."""
    n = int(n)
    if n < soil.substeps:
        raise ValueError(f"substeps = {n} is invalid: the stability bound needs at least "
                         f"{soil.substeps} (valid range [{soil.substeps}, inf))")
    soil.substeps = n
    soil.h = soil._dt / n
    soil._ipar[0] = n
    soil.report["substeps"] = n
