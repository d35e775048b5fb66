"""Bulldozing suite: a towed rigid wheel with and without bulldozing
(:mod:`mjsoil.soil.bulldozing`), on 3D soil through :func:`mjsoil.attach`.

The rig: a carriage of ``load`` on slide-x and slide-z joints carries a free
cylinder wheel; the load is applied quasi-statically (an upward support on
the carriage taken away over 1.5 s, then 0.5 s to settle), then a stiff
velocity servo tows the carriage at ``speed`` over ``distance``. Measured:

- the volume kept: the soil added to the rest level (the berms, net,
  ``-Σ E A / n_z``) against the displaced volume computed from the
  compaction field alone, ``Σ max(0, S_col - z_c) A`` (``z_c`` the columns'
  compaction capacity), to 2 %;
- the berms: the rut section 0.2 m behind the start of the tow, its berm
  height, and its steepest slope against the angle of repose;
The load is the larger of ``LOAD`` and the one that sinks the wheel (by
Bekker's rolling closed form) ``DISPLACE`` past the compaction capacity of
the 0.3 m column (``z_c = 0.3 (1 - ρ/ρ_max)``); presets that compact more
than a quarter of the wheel's diameter are skipped (snow).

- the motion resistance with and without bulldozing (mean soil force on the
  wheel against the travel over the second half of the tow); the growth is
  compared with Bekker's bulldozing resistance of a blade
  (:func:`mjsoil.terramechanics.bulldozing_resistance` at the wheel's
  sinkage) as an order of magnitude.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import terramechanics as T
from ..cosim.coupler import attach
from ..soil import presets as _presets
from ..soil.bulldozing import compaction_capacity
from ..vehicles import rovers
from .result import Check, Curve

#: rig: wheel radius, half width [m], carriage mass [kg], MuJoCo step [s]
RADIUS, HALF_WIDTH, LOAD, DT = 0.2, 0.06, 40.0, 0.002
#: [m/s] towing speed
SPEED = 0.3
#: [kg] the wheel's own mass; [m] the soil depth (the default flat terrain's)
WHEEL_MASS, DEPTH = 2.0, 0.3
#: [m] sinkage past the compaction capacity the suite's load aims at (Bekker's
#: rolling sinkage); presets whose target passes MAX_SINKAGE wheel diameters
#: (snow: its column compacts 24 cm) are skipped, nothing to displace
DISPLACE, MAX_SINKAGE = 0.015, 0.25


def rig_xml(radius=RADIUS, half_width=HALF_WIDTH, load=LOAD, timestep=DT) -> str:
    """MJCF of the towed-wheel rig (:func:`mjsoil.vehicles.rovers.wheel_rig_xml`
    towed): carriage (``load`` kg) on slide-x (velocity servo ``tow``, gain
    2e4 N s/m) and slide-z, a free 2 kg cylinder wheel of ``radius`` and
    ``half_width`` [m] on a hinge (the only geom that touches the soil)."""
    return rovers.wheel_rig_xml(radius, half_width, carriage_mass=load, wheel_mass=WHEEL_MASS,
                                timestep=timestep, tow_kv=20000.0, tow_force_limit=5000.0,
                                spin_damping=0.01)


def towed_wheel(preset="dry_sand", *, bulldozing=False, distance=0.6, cell=0.02,
                radius=RADIUS, half_width=HALF_WIDTH, load=LOAD, speed=SPEED, dims=3):
    """Run the rig; returns a dict: ``soil`` (the coupling), ``model``,
    ``data``, ``weight`` [N], ``static_sinkage`` [m] (after loading),
    ``resistance`` [N] and ``sinkage`` [m] (means over the tow's second
    half), ``pushing`` [N] the bulldozing work over that half per metre
    travelled (0 when off), ``x_start``, ``x_end`` [m] of the wheel centre
    over the tow, ``max_soil_speed`` [m/s] of any soil mass at the end."""
    m = mujoco.MjModel.from_xml_string(rig_xml(radius, half_width, load))
    d = mujoco.MjData(m)
    soil = attach(m, d, preset=preset, extent=(-0.4, distance + 0.6, -0.3, 0.3), cell=cell,
                  dims=dims, bulldozing=bulldozing)
    weight = float(m.body_subtreemass[1]) * float(-m.opt.gravity[2])
    cb, wb = m.body("carriage").id, m.body("wheel").id
    n_load, n_settle = int(round(1.5 / DT)), int(round(0.5 / DT))
    for k in range(n_load + n_settle):
        d.xfrc_applied[cb, 2] = weight * max(0.0, 1.0 - k / n_load)
        soil.step()
    static = -float(d.qpos[1])
    x0 = float(d.qpos[0])
    n_tow = int(round(distance / speed / DT))
    fx = np.empty(n_tow)
    z = np.empty(n_tow)
    w_half = x_half = 0.0
    for k in range(n_tow):
        if k == n_tow // 2:
            w_half = soil.bulldozing.work if soil.bulldozing is not None else 0.0
            x_half = float(d.qpos[0])
        d.ctrl[0] = speed * min(1.0, k / 100.0)
        soil.step()
        fx[k] = soil.body_wrench(wb)[0]
        z[k] = -d.qpos[1]
    half = slice(n_tow // 2, n_tow)
    vel = soil.carpet.state.vel
    pushing = ((soil.bulldozing.work - w_half) / (float(d.qpos[0]) - x_half)
               if soil.bulldozing is not None else 0.0)
    return dict(soil=soil, model=m, data=d, weight=weight, static_sinkage=static, pushing=pushing,
                resistance=-float(fx[half].mean()), sinkage=float(z[half].mean()),
                x_start=x0, x_end=float(d.qpos[0]),
                max_soil_speed=float(np.sqrt((vel ** 2).sum(axis=0)).max()))


def displaced_reference(soil) -> float:
    """Displaced volume [m³] from the compaction field alone: each column's
    compaction past its capacity, ``Σ max(0, S_col - z_c) A``."""
    c, b = soil.carpet, soil.bulldozing
    s = c.state.S.sum(axis=0)
    return float(np.maximum(s - b.zc, 0.0).sum() * c.model.cell_area)


def section(soil, x: float):
    """(y [m], surface - rest [m]) across the soil at the node column nearest ``x``."""
    cm = soil.carpet.model
    i = int(np.argmin(np.abs(cm.x - x)))
    return cm.y.copy(), (soil.carpet.surface()[:, i] - cm.rest_z[-1][:, i])


def _progress(progress, msg):
    if progress is not None:
        progress(msg)


def run(preset, *, quick=False, progress=None):
    """The suite (contract in :mod:`mjsoil.validation`)."""
    checks, curves, _ = measure(preset, quick=quick, progress=progress)
    return checks, curves


def measure(preset, *, quick=False, progress=None):
    """:func:`run`, plus a dict of the raw numbers (resistances [N],
    sinkages [m], volumes [m³], the bulldozing work [J]) and both runs."""
    params = _presets.get(preset)
    name = params.name
    bek = _presets.bekker(name)
    distance = 0.6 if quick else 0.8
    cell = 0.02
    load = LOAD
    if bek is not None:
        # a load that sinks the wheel DISPLACE past the column's compaction
        # capacity (Bekker's rolling sinkage, inverted), at least LOAD
        zc = float(compaction_capacity(params.bulk_density, DEPTH))
        z_t = zc + DISPLACE
        if z_t > MAX_SINKAGE * 2 * RADIUS:
            _progress(progress, f"bulldozing {name}: skipped, its column compacts "
                                f"{zc * 1e3:.0f} mm, past {MAX_SINKAGE:g} D of sinkage")
            return [], [], {}
        k = bek.k_c + 2 * HALF_WIDTH * bek.k_phi
        w_t = (z_t ** ((2 * bek.n + 1) / 2) * (3 - bek.n) * k * math.sqrt(2 * RADIUS) / 3)
        load = max(LOAD, w_t / 9.81 - WHEEL_MASS)
    case = (f"towed wheel D={2 * RADIUS:.2f} m b={2 * HALF_WIDTH:.2f} m W={load + WHEEL_MASS:.0f}"
            f" kg, {SPEED} m/s over {distance} m, cell {cell * 100:.0f} cm")
    _progress(progress, f"bulldozing {name}: towed wheel without bulldozing ({case})")
    off = towed_wheel(preset, bulldozing=False, distance=distance, cell=cell, load=load)
    _progress(progress, f"bulldozing {name}: towed wheel with bulldozing")
    on = towed_wheel(preset, bulldozing=True, distance=distance, cell=cell, load=load)
    soil = on["soil"]
    bz = soil.bulldozing
    checks = []
    ref_v = displaced_reference(soil)
    checks.append(Check("bulldozing", case, name, "berm volume [cm^3]", bz.berm_volume() * 1e6,
                        ref_v * 1e6, 0.02, True,
                        "displaced volume from the compaction field, sum max(0, S - z_c) A"))
    xs = on["x_start"] + 0.2
    y, h_on = section(soil, xs)
    _, h_off = section(off["soil"], xs)
    beside = np.abs(y) > HALF_WIDTH + 0.5 * soil.carpet.model.dy
    berm = float(h_on[beside].max())
    # the heap a berm's cross-section makes at the angle of repose α (a
    # triangle, both flanks at α): h = sqrt(area tan α), per side
    alpha = bz.repose_angle
    dyc = soil.carpet.model.dy
    area_side = 0.5 * float(np.maximum(h_on[beside], 0.0).sum() * dyc)
    h_ref = math.sqrt(area_side * math.tan(math.radians(alpha)))
    checks.append(Check("bulldozing", case, name, "berm height [mm]", berm * 1e3, h_ref * 1e3,
                        0.5, True, "triangular heap of the section's berm area at the angle "
                        "of repose (shape estimate)"))
    slope = float(np.degrees(np.arctan(np.abs(np.diff(h_on)) / dyc)).max())
    checks.append(Check("bulldozing", case, name, "steepest slope of the rut section [deg]",
                        slope, alpha, 0.1, True, "angle of repose (the relaxation's limit)"))
    d_r = on["resistance"] - off["resistance"]
    if bek is not None:
        rb = T.bulldozing_resistance(on["sinkage"], 2 * HALF_WIDTH, bek.cohesion,
                                     bek.friction_angle, bek.density * 9.81)
        checks.append(Check("bulldozing", case, name, "resistance growth [N]", d_r, rb, 0.9, True,
                            "Bekker's bulldozing resistance of a blade at the wheel's sinkage "
                            "(order of magnitude: within 0.1-1.9 x)"))
    ttl = f"Rut section {0.2:.1f} m into the tow, {name}"
    curves = [Curve(f"rut_section_bulldozing_{name}", ttl, "y [m]", "surface - rest [mm]",
                    "bulldozing on", tuple(y), tuple(h_on * 1e3)),
              Curve(f"rut_section_bulldozing_{name}", ttl, "y [m]", "surface - rest [mm]",
                    "bulldozing off", tuple(y), tuple(h_off * 1e3))]
    raw = dict(resistance_on=on["resistance"], resistance_off=off["resistance"],
               sinkage_on=on["sinkage"], sinkage_off=off["sinkage"],
               static_on=on["static_sinkage"], static_off=off["static_sinkage"],
               displaced=bz.displaced_volume, berm=bz.berm_volume(), reference=ref_v,
               kept=bz.kept_volume, eroded=bz.eroded_volume, work=bz.work,
               pushing=on["pushing"],
               tow=on["x_end"] - on["x_start"], max_soil_speed=on["max_soil_speed"],
               on=on, off=off)
    return checks, curves, raw


def plot(curves, path) -> None:
    """Draw the curves of one plot stem into ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for c in curves:
        ax.plot(c.x, c.y, "o-" if "on" in c.label else "s--", ms=3, label=c.label)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel(curves[0].xlabel)
    ax.set_ylabel(curves[0].ylabel)
    ax.set_title(curves[0].title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":      # the picture in docs/: python -m mjsoil.validation.bulldozing
    import sys
    chk, crv, raw = measure(sys.argv[1] if len(sys.argv) > 1 else "dry_sand", progress=print)
    for c in chk:
        print(f"{'PASS' if c.passed else 'FAIL'} {c.metric}: sim {c.sim:.4g} ref {c.ref:.4g} "
              f"({c.reference})")
    print({k: v for k, v in raw.items() if not isinstance(v, dict)})
    if crv:
        plot(crv, sys.argv[2] if len(sys.argv) > 2 else "docs/rut_section_bulldozing.png")
