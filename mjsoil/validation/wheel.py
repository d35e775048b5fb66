"""Single-wheel rig: a rigid wheel on a carriage, towed and driven at
prescribed slip, against terramechanics (issue #11, items 2 and 4).

The rig is a real MuJoCo model (a bevameter-style single-wheel tester):

- a *carriage* on a slide along x, held at the prescribed speed ``V`` by a
  stiff velocity servo (its force is what tows or holds back the wheel);
- an *axle* on a free vertical slide below it, carrying the load mass; the
  wheel is lowered onto the soil quasi-statically (an upward support force
  on the axle, equal to the load at first, faded out over ``T_LOAD`` s,
  then ``T_SETTLE`` s to settle) before anything moves;
- the *wheel* on a hinge about y: free for the towed wheel, or spun by a
  stiff velocity servo at ``ω = V / (r (1 - s))`` for slip ``s``.

The soil is the 2D carpet (``dims=2``) of strip width ``b``, the wheel's
width: the wheel's axis is along y and nothing varies across it, so the
strip is the wheel's own rut (a 2D strip has no side edges: its ``k_c/b``
comes only from the front and rear of the contact, see the report).

Measured in the steady part of each run (the last ``STEADY`` of the travel):
drawbar pull ``DP`` (the x force of the soil on the wheel; the carriage
servo's force is checked against it), the driving torque (the spin servo's),
the sinkage (the untouched surface under the axle minus the rim's bottom),
the carriage's speed (that it holds), and the soil: the fastest soil mass,
its accumulated plastic slip and the least depth left to the substratum.

References (:mod:`mjsoil.terramechanics`, same soil parameters): the towed
wheel's sinkage against Bekker's rolling closed form (front arc) and its
motion resistance against the compaction resistance at the simulation's own
sinkage; the driven wheel's DP/W, torque, sinkage, slip at DP = 0 and slip
sinkage against Wong–Reece with the peak of the normal stress at
``θ_m = (c1 + c2 s) θ1``, ``c1 = 0`` and Wong's measured ``c2 = 0.32``
(:func:`wong_reece_coefficients` says why ``c1 = 0``). The textbook pair
is reported beside it (info rows, dashed lines on the plots), not checked.
Each preset's load is
the one that sinks Bekker's rolling wheel by :data:`Z_TARGET` (dry sand
282 N, LETE sand 4008 N, snow 4.8 N).

What it measured (dry sand, 1 cm cells, 1 ms steps): the towed wheel's
resistance is Bekker's compaction resistance at its own sinkage (within
3 %); the driven wheel's torque follows the reference within 8 % over slip
0.1-0.4 (+19 % at 0.6), its DP/W lies +0.028..+0.036 above it at slip
0.1-0.3 (+0.055 at 0.4, +0.097 at 0.6; above the textbook c1's by
+0.095..+0.209), its DP changes sign at slip 0.078 (reference 0.079). Its
sinkage grows with slip far more than the reference's (17.3 against 1.2 mm
from slip 0 to 0.6; the textbook c1's 6.3): Wong–Reece's only slip sinkage
is its peak's forward shift, the soil's is the sheared soil carried away
(``dig``). The soil's shear transport (:data:`SHEAR_TRANSPORT`) deepens the
rut with slip further and is off here (:data:`TRANSPORT`). Grousers: see
:data:`DT` (their gain depends on the soil's substep).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .. import terramechanics as tm
from ..cosim.accuracy import set_substeps
from ..cosim.coupler import attach
from ..soil import presets
from .result import Check, Curve

G = 9.81
#: [s] the support force under the axle fades to zero over this time ...
T_LOAD = 1.5
#: ... then the wheel settles for this long before the carriage moves
T_SETTLE = 0.5
#: [s] carriage and spin ramp up to their set speeds over this time
T_RAMP = 0.3
#: the steady part of a run: this last fraction of the travel
STEADY = 0.4
#: MuJoCo time step [s]. The soil's own substep (the coupler's, from its
#: stability bound) is not converged everywhere at it (see the report and
#: ``run_wheel(substeps_factor=...)``): the smooth wheel on the sands is (dry
#: and LETE sand at slip 0.3: DP/W within 0.003 from 1x to 8x the
#: substeps), the rigid preset's driven wheel is not (DP/W at slip 0.1:
#: 0.201 at the coupler's 7 substeps per ms, 0.662 from 14 on; Wong-Reece
#: 0.580), nor are grousers (LETE sand's gain at slip 0.3: -0.012, +0.030,
#: +0.092, +0.132 at 1x, 2x, 4x, 8x)
DT = 0.001
#: the soil option of the rig: the shear transport of the soil the rim drags
#: (slip sinkage, :mod:`mjsoil.soil.bulldozing`), without the berms of the
#: compaction past capacity (Wong-Reece and Bekker have no bulldozing term)
SHEAR_TRANSPORT = dict(displace=False, shear_transport=True)
#: whether the rig's soil has it by default: off, the suite measures the
#: soil's default model (with it on, dry sand, 0.6 m runs: sinkage grows with
#: slip as Wong-Reece's at slip 0.3, 34.1 against 34.2 mm, but twice it at
#: 0.6, and DP/W moves away from Wong-Reece at 0.1-0.3: see the report)
TRANSPORT = False
#: the servos' velocity gains, per unit of the load: the carriage's
#: ``kv = SERVO_GAIN W / V`` [N s/m] and the spin's ``SERVO_GAIN W r² / V``
#: [N m s], so that a pull of DP/W (a torque of T/(W r)) leaves the speed
#: (the spin) short by DP/W (T/(W r)) / SERVO_GAIN of it: 0.02 % at DP = W.
#: (The gains were 2e5 N s/m and 2e4 N m s times max(1, W/350 N): the
#: rigid preset's wheel, 55.9 kN pulling 0.7 W, ran its carriage 1.2-1.3 %
#: fast, past the ±1 % the check allows, and its slip 0.287 for 0.3.) The
#: integrator (implicitfast) takes the velocity servos' damping implicitly:
#: stable at any gain.
SERVO_GAIN = 5000.0


NOTES = """
Single-wheel rig (a MuJoCo carriage, axle and wheel on the 2D soil of the
wheel's width): loaded quasi-statically, then towed or driven at prescribed
slip; values are the steady part of the run. Driven-wheel reference:
Wong-Reece with the peak of the normal stress at `theta_m = (c1 + c2 s)
theta1`, **c1 = 0** and Wong's measured **c2 = 0.32**, for every preset
(`wheel.wong_reece_coefficients`). The issue holds the same soil to Bekker's
closed form (item 1) and to Wong-Reece (item 2); with the textbook c1 = 0.43
(sand; clay 0.18) the zero-slip wheel sinks 23-28 % deeper than Bekker's on
the sands (dry sand 31.9 against 25.0 mm), so no soil could meet both.
Bekker's rolling wheel is the c1 = 0 member of Wong-Reece's family (the
peak under the axle at zero slip); Wong's c2, the peak's forward shift with
slip, is kept. A skidding wheel (c1 + c2 s < 0) keeps the peak at the
bottom. The textbook pair is shown as `info` rows (group "driven wheel
(info: Wong-Reece textbook c1)") and as the dashed line on the driven-wheel
plots. The reference's sinkage hardly grows with slip (its peak's shift
only: -1.8..+1.2 mm from slip 0 to 0.6 over the presets; the textbook's
0.6-6.3 mm); the soil's grows with the soil its rim shears away (dry sand
17 mm), hence the failing slip-sinkage and high-slip sinkage rows. The
servos' gains scale with the load (the rigid preset's 55.9 kN carriage ran
1.2-1.3 % fast with fixed gains). Not converged at the soil's own substep
(the coupler's, from its stability bound): the rigid preset's driven wheel
(DP/W at slip 0.1: 0.20 at it, 0.66 at twice as many substeps and beyond)
and grousers (LETE sand's gain: -0.012 at it, +0.13 at 8x); the smooth
wheels on the sands are (DP/W within 0.003 from 1x to 8x).
"""


@dataclass(frozen=True)
class Rig:
    """The rig's settings (SI). ``diameter`` [m], ``width`` [m] the wheel's;
    ``load`` [N] total vertical load W on the soil (wheel + axle weight);
    ``speed`` [m/s] carriage speed V; ``travel`` [m] per pass; ``cell`` [m]
    the soil's cell; ``grousers``: number of thin boxes on the rim (0: a
    smooth wheel), ``grouser_height`` [m] their radial height,
    ``grouser_thickness`` [m] their thickness along the rim."""

    diameter: float = 0.5
    width: float = 0.15
    load: float = 350.0
    speed: float = 0.1
    travel: float = 1.0
    cell: float = 0.01
    grousers: int = 0
    grouser_height: float = 0.01
    grouser_thickness: float = 0.004
    wheel_mass: float = 5.0

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter


def rig_xml(rig: Rig, *, driven: bool) -> str:
    """MJCF of the single-wheel rig (see the module docstring)."""
    r, hb = rig.radius, 0.5 * rig.width
    axle_mass = rig.load / G - rig.wheel_mass
    if axle_mass <= 0:
        raise ValueError(f"load = {rig.load!r} N is invalid: it must exceed the wheel's weight "
                         f"{rig.wheel_mass * G:.4g} N (valid range ({rig.wheel_mass * G:.4g}, inf))")
    grousers = []
    for k in range(rig.grousers):
        a = 2 * math.pi * k / rig.grousers
        rc = r + 0.5 * rig.grouser_height - 0.002      # rooted 2 mm inside the rim
        # a thin radial plate across the wheel's width
        grousers.append(
            f'<geom name="grouser{k}" type="box" size="{0.5 * rig.grouser_height + 0.002} {hb} '
            f'{0.5 * rig.grouser_thickness}" '
            f'pos="{rc * math.cos(a):.6f} 0 {rc * math.sin(a):.6f}" '
            f'euler="0 {-math.degrees(a):.6f} 0" mass="0.01"/>')
    # servo gains (SERVO_GAIN): a steady pull DP leaves the carriage DP/kv
    # slow, a torque T the wheel T/kv_spin slow
    kv_cart = SERVO_GAIN * rig.load / rig.speed
    kv_spin = SERVO_GAIN * rig.load * r * r / rig.speed
    spin = (f'<velocity name="spin_v" joint="spin" kv="{kv_spin:.6g}"/>'
            if driven else "")
    return f"""
<mujoco model="single_wheel_rig">
  <option timestep="{DT}" integrator="implicitfast"/>
  <worldbody>
    <body name="carriage" pos="0 0 {r:.6f}">
      <joint name="cart_x" type="slide" axis="1 0 0"/>
      <geom type="box" size=".05 .05 .05" mass="20" contype="0" conaffinity="0" group="3"/>
      <body name="axle">
        <joint name="axle_z" type="slide" axis="0 0 1" damping="{2.0 * rig.load:.6g}"/>
        <geom type="sphere" size=".02" mass="{axle_mass:.6g}" contype="0" conaffinity="0"
              group="3"/>
        <body name="wheel">
          <joint name="spin" type="hinge" axis="0 1 0"/>
          <geom name="wheel_geom" type="cylinder" zaxis="0 1 0" size="{r:.6f} {hb:.6f}"
                mass="{rig.wheel_mass:.6g}"/>
          {''.join(grousers)}
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="cart_v" joint="cart_x" kv="{kv_cart:.6g}"/>
    {spin}
  </actuator>
</mujoco>"""


@dataclass
class Run:
    """One run's steady values (SI) and series. ``drawbar_pull`` [N] soil's x
    force on the wheel (along travel); ``cart_force`` [N] the carriage servo's
    force on the carriage (≈ -DP in steady state); ``torque`` [N m] the spin
    servo's (0 towed); ``sinkage`` [m]; ``speed`` [m/s] carriage speed (mean),
    ``speed_spread`` its max deviation; ``slip`` [-] measured
    ``1 - V/(r ω)``; ``soil_speed`` [m/s] fastest soil mass at the end;
    ``soil_slip`` [m] largest plastic shear slip; ``depth_left`` [m] least
    soil depth above the substratum; ``passes``: per pass (sinkage under the
    wheel [m], rut depth left behind [m])."""

    drawbar_pull: float = 0.0
    cart_force: float = 0.0
    torque: float = 0.0
    sinkage: float = 0.0
    vertical: float = 0.0
    speed: float = 0.0
    speed_spread: float = 0.0
    slip: float = 0.0
    soil_speed: float = 0.0
    soil_slip: float = 0.0
    depth_left: float = 0.0
    passes: list = field(default_factory=list)


def run_wheel(preset, rig: Rig, slip=None, *, passes=1, progress=None, each=None,
              transport=None, substeps_factor=1) -> Run:
    """Load the wheel quasi-statically, then move it ``passes`` times over
    the same stretch (alternating direction), towed (``slip=None``) or
    driven at slip ``slip``. ``transport``: the soil's shear transport
    (:data:`SHEAR_TRANSPORT`, slip sinkage) on or off (default
    :data:`TRANSPORT`). ``substeps_factor`` (int >= 1): the soil's substeps
    per physics step, as a multiple of the coupler's own choice (a
    convergence check). Returns the steady values of the last pass."""
    transport = TRANSPORT if transport is None else bool(transport)
    driven = slip is not None
    m = mujoco.MjModel.from_xml_string(rig_xml(rig, driven=driven))
    d = mujoco.MjData(m)
    r, V, L = rig.radius, rig.speed, rig.travel
    soil = attach(m, d, preset=preset, cell=rig.cell, dims=2, width=rig.width,
                  extent=(-0.5 - r, L + 0.5 + r),
                  bulldozing=SHEAR_TRANSPORT if transport else None)
    factor = int(substeps_factor)
    if factor != substeps_factor or factor < 1:
        raise ValueError(f"substeps_factor = {substeps_factor!r} is invalid: valid range is "
                         f"the integers [1, inf)")
    if factor > 1:
        set_substeps(soil, soil.substeps * factor)
    car = soil.carpet
    wid, aid = m.body("wheel").id, m.body("axle").id
    qx = m.joint("cart_x").qposadr[0]
    vx = m.joint("cart_x").dofadr[0]
    qz = m.joint("axle_z").qposadr[0]
    vspin = m.joint("spin").dofadr[0]
    W = rig.load
    n_load = int(round(T_LOAD / DT))
    for k in range(n_load + int(round(T_SETTLE / DT))):
        d.xfrc_applied[aid, 2] = W * max(0.0, 1.0 - k / n_load)
        soil.step()
    d.xfrc_applied[aid, 2] = 0.0
    omega = V / (r * (1.0 - slip)) if driven else 0.0
    out = Run()
    x_rest = car.model.x
    z_rest = car.model.rest_z[-1, 0]
    n_pass = int(round(L / V / DT))
    n_ramp = int(round(T_RAMP / DT))
    steady0 = int((1.0 - STEADY) * n_pass)
    for p in range(passes):
        sgn = 1.0 if p % 2 == 0 else -1.0
        surf0 = car.surface()[0].copy()          # the surface this pass meets
        acc = []
        for k in range(n_pass):
            ramp = min(1.0, (k + 1) / n_ramp)
            d.ctrl[0] = sgn * V * ramp
            if driven:
                d.ctrl[1] = sgn * omega * ramp
            soil.step()
            if k >= steady0:
                xc = float(d.qpos[qx])
                zc = r + float(d.qpos[qz])
                # the surface this pass found under the axle (before the wheel came)
                s_here = float(np.interp(xc, x_rest, surf0))
                acc.append((sgn * soil.wrench_body[wid, 0], sgn * d.actuator_force[0],
                            sgn * d.actuator_force[1] if driven else 0.0,
                            s_here - (zc - r), soil.wrench_body[wid, 2],
                            sgn * float(d.qvel[vx]), sgn * float(d.qvel[vspin])))
                if each is not None:
                    each(soil, m, d)
        a = np.array(acc)
        mid = (x_rest > 0.3 * L) & (x_rest < 0.7 * L)
        rut = float(np.mean(z_rest[mid] - car.surface()[0][mid]))
        out.passes.append((float(a[:, 3].mean()), rut))
        if progress is not None:
            progress(f"pass {p + 1}/{passes}")
    out.drawbar_pull = float(a[:, 0].mean())
    out.cart_force = float(a[:, 1].mean())
    out.torque = float(a[:, 2].mean())
    out.sinkage = float(a[:, 3].mean())
    out.vertical = float(a[:, 4].mean())
    out.speed = float(a[:, 5].mean())
    out.speed_spread = float(np.abs(a[:, 5] - V).max())
    om = float(a[:, 6].mean())
    out.slip = 1.0 - out.speed / (r * om) if om != 0 else -math.inf
    st = car.state
    out.soil_speed = float(np.sqrt((st.vel ** 2).sum(axis=0)).max())
    out.soil_slip = float(st.slip.max())
    out.depth_left = float((car.surface() - car.model.substratum).min())
    return out


# --- the suite --------------------------------------------------------------------------

#: the sinkage [m] Bekker's closed form gives the towed wheel: each preset's
#: load is chosen for it (mid-range of the presets' calibration, 5-50 mm)
Z_TARGET = 0.025
#: slips of the driven wheel (quick: a subset)
SLIPS = (-0.2, 0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8)
SLIPS_QUICK = (-0.2, 0.1, 0.3, 0.6)
#: slips of the targets (issue #11): DP/W within ±0.05, torque and sinkage within 20 %
TARGET_SLIPS = (0.1, 0.6)
TOL_DPW = 0.05
TOL_REL = 0.20
#: Wong-Reece's theta_m = (c1 + c2 s) theta1: Wong & Reece (1967) measured
#: c1 = 0.43, c2 = 0.32 on sand and c1 = 0.18 (c2 the same) on clay (as
#: quoted by Wong, Theory of Ground Vehicles); the other presets take sand's
#: (no published pair for them). These textbook values are reported beside
#: the reference (info rows, dashed curves), not checked: see
#: :func:`wong_reece_coefficients`
WONG_REECE_CLAY = ("clay",)
#: the reference's c1: the peak of the normal stress under the axle at zero
#: slip, where Bekker's rolling wheel has it (issue #11: the same soil is
#: held to Bekker's closed form, item 1, and to Wong-Reece, item 2)
WONG_REECE_C1_REFERENCE = 0.0


def wong_reece_textbook(preset) -> tuple:
    """``(c1, c2)`` that Wong and Reece measured (sand's, or clay's c1 for
    :data:`WONG_REECE_CLAY`): shown beside the reference, not checked."""
    c1 = tm.WONG_REECE_C1_CLAY if preset in WONG_REECE_CLAY else tm.WONG_REECE_C1
    return c1, tm.WONG_REECE_C2


def wong_reece_coefficients(preset) -> tuple:
    """``(c1, c2)`` of the driven wheel's reference, Wong-Reece's angle of
    maximum normal stress ``theta_m = (c1 + c2 s) theta1``, for every preset:
    ``c1 = 0`` (:data:`WONG_REECE_C1_REFERENCE`) with Wong's measured
    ``c2 = 0.32`` (the peak's forward shift with slip).

    Why not the textbook ``c1`` (0.43 sand, 0.18 clay,
    :func:`wong_reece_textbook`): the issue holds the same soil to Bekker's
    closed form for the rolling wheel (item 1, within 10 %) and to
    Wong-Reece (item 2). With ``c1 = 0.43`` the rig's zero-slip wheel on dry
    sand sinks 31.9 mm against the closed form's 25.0 (+28 %): no soil meets
    both. Bekker's rolling wheel is the ``c1 = 0`` member of Wong-Reece's
    family (the peak under the axle at zero slip, Bekker's pressure over the
    front arc: dry sand 24.7 mm, Bekker's exact front arc 24.9), so ``c1 = 0`` keeps item 2 consistent with item 1 at zero
    slip; Wong's ``c2`` is kept, not set to 0, as the one measured part of
    the peak's place that item 1 does not fix. The pair is the same for
    every ``preset``."""
    return WONG_REECE_C1_REFERENCE, tm.WONG_REECE_C2


def driven_reference(W, D, b, slip, bk, c1, c2):
    """Wong-Reece's solution (:func:`mjsoil.terramechanics.wong_reece`) of
    the rig's wheel at ``slip`` with the peak at ``theta_m = max(c1 + c2 s, 0)
    theta1``: a skidding wheel (``s < 0``) of the ``c1 = 0`` reference keeps
    its peak at the bottom (Bekker's rolling distribution), as the solver's
    rear arc ends at the bottom (no rebound) and a peak behind it has no arc
    to lie on. ``W`` [N], ``D``, ``b`` [m], ``bk`` the preset's Bekker soil."""
    if c1 + c2 * slip < 0.0:
        c1, c2 = 0.0, 0.0
    return tm.wong_reece(W, D, b, slip, bk, c1=c1, c2=c2)


#: slip of the grouser comparison and of the multi-pass wheel (towed: None)
GROUSER_SLIP = 0.3
PASSES = 4


def rig_for(preset: str, **kw) -> Rig:
    """The rig for ``preset``: the load that sinks Bekker's rolling wheel
    (D = 0.5 m, b = 0.15 m) by :data:`Z_TARGET`, the wheel a fifth of it."""
    bk = presets.bekker(preset)
    base = Rig(**kw)
    n, D, b = bk.n, base.diameter, base.width
    # Bekker's closed form solved for W: z0^((2n+1)/2) (3-n)(k_c + b k_phi) √D / 3
    W = Z_TARGET ** ((2 * n + 1) / 2) * (3 - n) * (bk.k_c + b * bk.k_phi) * math.sqrt(D) / 3
    kw.setdefault("load", float(f"{W:.4g}"))
    kw.setdefault("wheel_mass", float(f"{0.2 * kw['load'] / G:.3g}"))
    return Rig(**kw)


def _bound(group, case, preset, metric, value, lo, hi, reference):
    """A check that ``value`` lies in [lo, hi], as ``ref ± tol`` (absolute)."""
    return Check(group, case, preset, metric, value, 0.5 * (lo + hi), 0.5 * (hi - lo), rel=False,
                 reference=reference)


def soil_speed_bound(preset, rig: Rig, o: Run, rim_speed: float) -> float:
    """The fastest a soil mass may move under the wheel [m/s]: dragged with
    the rim (carriage speed plus the rim's speed ``rim_speed``), plus the
    elastic rebound of a mass the rim leaves: all the elastic energy its
    anchors can hold under the wheel's pressure ``p`` (Bekker's at the
    measured sinkage) turned into speed,
    ``sqrt(p²/k_vert + τ²/k_horiz) / sqrt(ρ h)`` with ``τ = c + p tan φ``
    and ``ρ h`` the soil's areal density. Measured: masses leaving the rim
    snap back at 0.35-1.7 m/s, none in contact. A runaway (issue #11: masses
    at 10-15 m/s, metres of plastic slip) is far above it, and the plastic
    slip check catches it too."""
    p, bk = presets.get(preset), presets.bekker(preset)
    sink = max(o.sinkage, 0.0)
    pressure = (bk.k_c / rig.width + bk.k_phi) * sink ** bk.n
    tau = p.cohesion + pressure * p.tan_phi
    energy = pressure ** 2 / p.k_vert + tau ** 2 / p.k_horiz
    return rig.speed + rim_speed + math.sqrt(energy / p.areal_density)


def _soil_checks(group, case, preset, o: Run, rig: Rig, rim_speed):
    """The soil under the wheel: no mass faster than the rim drags it plus
    its elastic rebound (:func:`soil_speed_bound`), dug no deeper than the
    substratum, and no plastic shear slip beyond the rim's own slip over
    the travel."""
    travel = rig.travel
    return [
        _bound(group, case, preset, "fastest soil mass [m/s]", o.soil_speed, 0.0,
               soil_speed_bound(preset, rig, o, rim_speed),
               "bounded by carriage + rim speed + elastic rebound"),
        _bound(group, case, preset, "soil left above substratum [m]", o.depth_left, 0.0, 1.0,
               "soil depth > 0 (never dug through)"),
        _bound(group, case, preset, "largest plastic shear slip [m]", o.soil_slip, 0.0,
               max(travel, rim_speed * travel / rig.speed), "bounded by the rim's travel"),
    ]


def run(preset, *, quick=False, progress=None):
    """The wheel suite on ``preset`` (a name with Bekker parameters):
    towed wheel, driven wheel against slip, grousers, multi-pass. Returns
    ``(checks, curves)`` (see :mod:`mjsoil.validation`); nothing for a
    preset without Bekker parameters (``pulverulent``: no reference)."""
    bk = presets.bekker(preset)
    if bk is None:
        return [], []
    say = progress or (lambda msg: None)
    rig = rig_for(preset)
    W, D, b, r, V = rig.load, rig.diameter, rig.width, rig.radius, rig.speed
    case0 = f"D={D} m, b={b} m, W={W:g} N, V={V} m/s, cell {rig.cell * 100:g} cm, 2D"
    checks, curves = [], []

    # towed: Bekker's rolling sinkage, compaction resistance at its own sinkage
    say("towed wheel")
    o = run_wheel(preset, rig, None)
    z0 = tm.bekker_wheel_sinkage(W, D, b, bk.n, bk.k_c, bk.k_phi)
    # the load whose closed-form sinkage is the simulated one: R_c at that sinkage
    w_own = W * (o.sinkage / z0) ** ((2 * bk.n + 1) / 2) if o.sinkage > 0 else W
    rc = tm.compaction_resistance(w_own, D, b, bk.n, bk.k_c, bk.k_phi)
    g = "towed wheel"
    checks += [
        Check(g, case0, preset, "sinkage [mm]", o.sinkage * 1e3, z0 * 1e3, 0.10,
              reference="Bekker closed form (rolling, front arc)"),
        Check(g, case0, preset, "motion resistance [N]", -o.drawbar_pull, rc, 0.10,
              reference="Bekker compaction resistance at the simulated sinkage"),
        Check(g, case0, preset, "carriage speed [m/s]", o.speed, V, 0.01,
              reference="prescribed"),
    ]
    checks += _soil_checks(g, case0, preset, o, rig, abs(V / (1 - o.slip)))

    # driven: DP/W, torque, sinkage against Wong–Reece (c1 = 0, Wong's c2; the
    # textbook c1 beside it as info: see wong_reece_coefficients)
    c1, c2 = wong_reece_coefficients(preset)
    t1, t2 = wong_reece_textbook(preset)
    ref_name = f"Wong-Reece, c1 = {c1:g}, c2 = {c2:g}"
    txt_name = f"Wong-Reece textbook c1 = {t1:g}, c2 = {t2:g} (info)"
    slips = SLIPS_QUICK if quick else SLIPS
    rows = []
    g = "driven wheel"
    g_info = "driven wheel (info: Wong-Reece textbook c1)"
    for s in slips:
        say(f"driven wheel, slip {s}")
        o = run_wheel(preset, rig, s)
        wr = driven_reference(W, D, b, s, bk, c1, c2)
        rows.append((s, o, wr))
        case = f"{case0}, slip {s:g}"
        checks.append(Check(g, case, preset, "carriage speed [m/s]", o.speed, V, 0.01,
                            reference="prescribed"))
        checks += _soil_checks(g, case, preset, o, rig, V / (1 - s))
        if TARGET_SLIPS[0] <= s <= TARGET_SLIPS[1]:
            tb = driven_reference(W, D, b, s, bk, t1, t2)
            for grp, ref, name, tol_d, tol_r in ((g, wr, ref_name, TOL_DPW, TOL_REL),
                                                 (g_info, tb, txt_name, math.inf, math.inf)):
                checks += [
                    Check(grp, case, preset, "DP/W [-]", o.drawbar_pull / W,
                          ref.drawbar_pull / W, tol_d, rel=False, reference=name),
                    Check(grp, case, preset, "torque [N m]", o.torque, ref.torque, tol_r,
                          reference=name),
                    Check(grp, case, preset, "sinkage [mm]", o.sinkage * 1e3, ref.sinkage * 1e3,
                          tol_r, reference=name),
                ]
    sl = np.array([s for s, _, _ in rows])
    dpw = np.array([o.drawbar_pull / W for _, o, _ in rows])
    s_ref = np.linspace(slips[0], slips[-1], 41)
    ref = [driven_reference(W, D, b, float(s), bk, c1, c2) for s in s_ref]
    txt = [driven_reference(W, D, b, float(s), bk, t1, t2) for s in s_ref]
    # the slip where DP changes sign (linear between the two slips around it)
    z_sim_dp0 = _zero(sl, dpw)
    checks.append(Check(g, case0, preset, "slip at DP = 0 [-]", z_sim_dp0,
                        _zero(s_ref, [x.drawbar_pull for x in ref]), 0.1, rel=False,
                        reference=f"{ref_name} (same sign change near zero slip)"))
    checks.append(Check(g_info, case0, preset, "slip at DP = 0 [-]", z_sim_dp0,
                        _zero(s_ref, [x.drawbar_pull for x in txt]), math.inf, rel=False,
                        reference=txt_name))
    # slip sinkage: from the lowest slip >= 0 to the highest target slip
    z_sim = {s: o.sinkage for s, o, _ in rows}
    z_wr = {s: wr.sinkage for s, _, wr in rows}
    s_lo = min(s for s in z_sim if s >= 0)
    s_hi = max(s for s in z_sim if s <= TARGET_SLIPS[1])
    dz, dz_ref = (z_sim[s_hi] - z_sim[s_lo]) * 1e3, (z_wr[s_hi] - z_wr[s_lo]) * 1e3
    # grows, by no more than twice Wong-Reece's growth plus the sinkage tolerance
    # (Wong-Reece's own growth is small, on mud even slightly negative)
    hi = 2.0 * max(dz_ref, 0.0) + TOL_REL * z_wr[s_hi] * 1e3
    checks.append(_bound(g, f"{case0}, slip {s_lo:g} -> {s_hi:g}", preset,
                         "slip sinkage [mm]", dz, 0.0, hi,
                         f"grows with slip, up to twice {ref_name}'s {dz_ref:.2f} mm "
                         f"+ {TOL_REL:.0%} of its sinkage"))
    z_txt = {s: driven_reference(W, D, b, s, bk, t1, t2).sinkage for s in (s_lo, s_hi)}
    checks.append(Check(g_info, f"{case0}, slip {s_lo:g} -> {s_hi:g}", preset,
                        "slip sinkage [mm]", dz, (z_txt[s_hi] - z_txt[s_lo]) * 1e3, math.inf,
                        rel=False, reference=txt_name))
    plot = f"driven_wheel_{preset}"
    for key, ylabel, k_sim, k_ref in (
            ("DP/W", "drawbar pull / load [-]", lambda o: o.drawbar_pull / W,
             lambda x: x.drawbar_pull / W),
            ("torque", "driving torque [N m]", lambda o: o.torque, lambda x: x.torque),
            ("sinkage", "sinkage [mm]", lambda o: o.sinkage * 1e3, lambda x: x.sinkage * 1e3)):
        stem = f"{plot}_{key.lower().replace('/', '')}"
        title = f"Driven wheel on {preset}: {key} against slip ({case0})"
        curves.append(Curve(stem, title, "slip [-]", ylabel, "simulated", tuple(sl),
                            tuple(k_sim(o) for _, o, _ in rows), tuple(s_ref),
                            tuple(k_ref(x) for x in ref), ref_name))
        # the textbook c1 as a second, dashed line (no points of its own)
        curves.append(Curve(stem, title, "slip [-]", ylabel, "", (), (), tuple(s_ref),
                            tuple(k_ref(x) for x in txt), txt_name, ref_style="--"))

    # grousers: more traction at the same slip
    say("grousers")
    smooth = next((o for s, o, _ in rows if s == GROUSER_SLIP), None) or \
        run_wheel(preset, rig, GROUSER_SLIP)
    gr = run_wheel(preset, rig_for(preset, grousers=12, grouser_height=0.02), GROUSER_SLIP)
    # the most any wheel can pull: the soil's shear strength over the contact,
    # c b L + W tan φ (L the contact length r θ1), less nothing
    theta1 = math.acos(max(-1.0, 1.0 - gr.sinkage / r))
    most = (bk.cohesion * b * r * theta1 + W * math.tan(math.radians(bk.friction_angle))) / W
    checks.append(_bound("grousers", f"{case0}, 12 grousers of 2 cm, slip {GROUSER_SLIP}",
                         preset, "DP/W gain over the smooth wheel [-]",
                         (gr.drawbar_pull - smooth.drawbar_pull) / W, 0.0,
                         most - smooth.drawbar_pull / W,
                         "a gain, below the Mohr-Coulomb limit (c A + W tan phi)/W"))

    # multi-pass: the same towed wheel over the same rut
    say("multi-pass")
    npass = 3 if quick else PASSES
    mp = run_wheel(preset, rig, None, passes=npass)
    ruts = [0.0] + [rut for _, rut in mp.passes]
    inc = np.diff(ruts)
    for k in range(1, npass):
        checks.append(_bound("multi-pass", f"{case0}, towed, pass {k + 1}", preset,
                             "rut increment / previous increment [-]",
                             inc[k] / inc[k - 1] if inc[k - 1] > 0 else math.inf, 0.0, 1.0,
                             "each further pass adds less (pre-compacted soil)"))
    curves.append(Curve(f"multipass_{preset}", f"Multi-pass on {preset}: rut depth ({case0})",
                        "pass [-]", "rut depth [mm]", "simulated (towed)",
                        tuple(range(npass + 1)), tuple(1e3 * z for z in ruts)))
    return checks, curves


def _zero(x, y):
    """First x where y changes sign upward (linear between points); nan if none."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    for k in range(len(x) - 1):
        if y[k] <= 0.0 < y[k + 1]:
            return float(x[k] - y[k] * (x[k + 1] - x[k]) / (y[k + 1] - y[k]))
    return math.nan
