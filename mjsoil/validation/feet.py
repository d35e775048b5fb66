"""Small feet on the soil (issue #11): sphere and capsule indenters of a few
centimetres, loaded quasi-statically, against Bekker's pressure-sinkage law
integrated over the foot's cap, the bearing capacity (Terzaghi), and the
rigid substratum; and a 16 kg quadruped standing under its PD servos.

The references:

* Bekker's column picture: each column of soil under the foot is compacted
  by the depth ``w(x, y)`` of the foot's lowest surface below the original
  surface, and pushes back ``p = (k_c/b + k_φ) w^n``. The load at sinkage
  ``z`` is the integral of ``p`` over the contact patch (the foot's true
  cap, not its parabolic approximation, which is 25-35 % off once ``z``
  nears the radius). ``b`` is Bekker's smaller dimension of the patch,
  taken as ``2 A / P`` (area over half the perimeter): the radius of a disc,
  the width of a long strip; it is also the scale on which the carpet's
  edge links carry load out of the patch (their force per area goes as
  ``P / A``). A sphere, and a capsule standing on its end (whose cylinder
  only ever touches the soil with vertical sides), follow
  :func:`bekker_sphere_sinkage`; a capsule lying on its side
  :func:`bekker_capsule_sinkage`.
* Terzaghi's bearing capacity of a circular footing of the patch's radius,
  ``q_u = 1.3 c N_c + 0.3 γ B N_γ`` (surface footing, ``B`` the diameter):
  below ``q_u A`` the foot must stay up (no punch-through).

Loading: a support force on the foot's vertical slider, taken away over
``RAMP`` s, then ``HOLD`` s to settle (a dead load dropped on a plastic
soil sinks up to ~2x deeper).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import _validate as v
from .. import terramechanics as tm
from ..cosim.coupler import attach
from ..soil import presets
from ..soil import terrain as _terrain
from .result import Check, Curve

#: [s] support taken away over RAMP, then HOLD to settle
RAMP, HOLD = 1.5, 1.0
#: allowed error of the sinkage against Bekker's cap integral (issue #11)
SINKAGE_TOL = 0.25
#: [m] soil depth of the rigs
DEPTH = 0.3
_G = 9.81


# --------------------------------------------------------------- references
def _solve(load, W, hi):
    """Sinkage z in (0, hi] [m] where ``load(z)`` [N] (increasing) reaches W."""
    lo = 1e-7
    if load(hi) < W:
        return math.inf
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if load(mid) < W else (lo, mid)
    return math.sqrt(lo * hi)


def _law(soil):
    """Bekker's ``(k_c, k_φ, n)`` of ``soil``: a preset name gives its
    terramechanics numbers (:func:`mjsoil.soil.presets.bekker`: the carpet's
    own plastic law differs, it leaves room for the elastic give), a
    :class:`SoilParams` with power hardening its own law."""
    if isinstance(soil, str):
        b = presets.bekker(soil)
        if b is None:
            raise ValueError(f"soil = {soil!r} has no Bekker parameters (valid: "
                             f"{', '.join(presets.BEKKER)})")
        return b.k_c, b.k_phi, b.n
    if soil.hardening != "power":
        raise ValueError(f"soil: Bekker's law needs power hardening, {soil.name!r} has "
                         f"{soil.hardening!r}")
    return soil.k_c, soil.k_phi, soil.n


def bekker_sphere_sinkage(W, R, soil, *, nodes=4001, z_max=None):
    """Sinkage [m] of a sphere of radius ``R`` [m] under load ``W`` [N] on a
    Bekker soil (``soil`` a preset name or SoilParams with power hardening, see
    :func:`_law`):
    ``W = ∫ (k_c/a + k_φ) w(r)^n 2π r dr`` over the patch ``r < a``, with the
    sphere's true depth ``w(r) = z - R + sqrt(R² - r²)`` and ``a`` the patch
    radius (``sqrt(R² - (R - z)²)``, ``R`` once ``z > R``). ``inf`` if the
    soil does not carry W within a sinkage of ``z_max`` [m] (default 10 R;
    the suite passes the soil's depth: beyond it the rock carries)."""
    k_c, k_phi, n = _law(soil)

    def load(z):
        a = math.sqrt(R * R - (R - z) ** 2) if z < R else R
        r = np.linspace(0.0, a, nodes)
        w = np.clip(z - R + np.sqrt(np.maximum(R * R - r * r, 0.0)), 0.0, None)
        return float(np.trapezoid(2 * math.pi * r * (k_c / a + k_phi) * w ** n, r))
    return _solve(load, W, 10.0 * R if z_max is None else z_max)


def bekker_capsule_sinkage(W, R, half, soil, *, nodes=401, z_max=None):
    """Sinkage [m] of a capsule lying on its side (axis horizontal; radius
    ``R``, cylinder half-length ``half`` [m]) under load ``W`` [N]: the
    depth ``w = z - R + sqrt(R² - y²)`` over the cylinder (``|x| <= half``)
    and the spherical ends beyond, integrated on a fine grid, with
    ``b = 2 A / P`` of the patch (a stadium: ``A = 4 half a + π a²``,
    ``P = 4 half + 2π a``). ``inf`` beyond ``z_max`` [m] (default 10 R)."""
    k_c, k_phi, n = _law(soil)

    def load(z):
        a = math.sqrt(R * R - (R - z) ** 2) if z < R else R
        xs = np.linspace(0.0, half + a, nodes)
        ys = np.linspace(0.0, a, nodes)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        ex = np.maximum(X - half, 0.0)
        w = np.clip(z - R + np.sqrt(np.maximum(R * R - Y * Y - ex * ex, 0.0)), 0.0, None)
        w = np.where(Y * Y + ex * ex < R * R, w, 0.0)
        b = 2.0 * (4 * half * a + math.pi * a * a) / (4 * half + 2 * math.pi * a)
        f = (k_c / b + k_phi) * w ** n
        return 4.0 * float(np.trapezoid(np.trapezoid(f, ys, axis=1), xs))
    return _solve(load, W, 10.0 * R if z_max is None else z_max)


def bearing_capacity(R, soil, depth=0.0):
    """Terzaghi's ultimate load [N] of a circular footing of radius ``R`` [m]
    at ``depth`` [m] below the surface (0: a surface footing):
    ``π R² (1.3 c N_c + γ depth N_q + 0.3 γ 2R N_γ)`` (factors from
    :func:`mjsoil.terramechanics.terzaghi_factors`; the overburden term
    ``γ D N_q`` is the embedded footing's)."""
    p = presets.get(soil) if isinstance(soil, str) else soil
    depth = v.nonnegative("depth", depth, "m")
    n_c, n_q, n_g = tm.terzaghi_factors(p.friction_angle)
    gamma = p.bulk_density * _G
    q = 1.3 * p.cohesion * n_c + gamma * depth * n_q + 0.3 * gamma * 2.0 * R * n_g
    return math.pi * R * R * q


# --------------------------------------------------------------------- rigs
def _foot_xml(kind, R, M, half=0.0):
    if kind == "sphere":
        geom = f'<geom name="foot" type="sphere" size="{R}" mass="{M}"/>'
        z0 = R
    elif kind == "capsule_lying":
        geom = (f'<geom name="foot" type="capsule" size="{R} {half}" mass="{M}" '
                f'euler="0 90 0"/>')
        z0 = R
    elif kind == "capsule_standing":
        geom = f'<geom name="foot" type="capsule" size="{R} {half}" mass="{M}"/>'
        z0 = R + half
    else:
        raise ValueError(f"kind: {kind!r}, expected sphere, capsule_lying or capsule_standing")
    return f"""<mujoco><option timestep="0.002"/><worldbody>
<body name="foot" pos="0 0 {z0 + 0.0005}"><joint name="z" type="slide" axis="0 0 1"
 damping="{2 * M * 30}"/>{geom}</body></worldbody></mujoco>""", z0


def press_foot(preset, kind, R, W, *, cell=0.01, half=0.0, depth=DEPTH, ramp=RAMP,
               hold=HOLD, extent=0.15):
    """A foot (``kind``: sphere, capsule_lying, capsule_standing) of radius
    ``R`` [m] pressed by ``W`` [N] quasi-statically on a vertical slider.
    Returns a dict: ``sinkage`` [m] (original surface minus the foot's
    lowest point, at the end), ``lowest`` [m] the lowest point's height
    above the substratum over the run, ``load`` [N] the soil's vertical
    force on the foot at the end, ``vmax`` [m/s] the soil's fastest mass
    over the hold, ``shift`` [m] the largest in-plane displacement of a
    soil mass, ``slip`` [m] the largest accumulated shear slip."""
    xml, z0 = _foot_xml(kind, R, W / _G, half)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    soil = attach(m, d, preset=preset, cell=cell, terrain=_terrain.flat(depth=depth),
                  extent=(-extent, extent, -extent, extent))
    cm, st = soil.carpet.model, soil.carpet.state
    sub = float(cm.substratum.min())
    top0 = float(cm.rest_z[-1].max())
    b = m.body("foot").id
    n_ramp = int(round(ramp / m.opt.timestep))
    n = n_ramp + int(round(hold / m.opt.timestep))
    lowest = math.inf
    vmax = 0.0
    for k in range(n):
        d.xfrc_applied[b, 2] = W * max(0.0, 1.0 - d.time / ramp)
        soil.step()
        low = d.xpos[b, 2] - z0
        lowest = min(lowest, low - sub)
        if k >= n_ramp:
            vmax = max(vmax, float(np.abs(st.vel[:, -1]).max()))
    return dict(sinkage=top0 - (d.xpos[b, 2] - z0), lowest=lowest,
                load=float(soil.body_wrench("foot")[2]), vmax=vmax,
                shift=float(np.hypot(st.u[0, -1], st.u[1, -1]).max()),
                slip=float(st.slip.max()))


def quadruped_xml(foot_radius=0.025, *, timestep=0.002):
    """A 16.4 kg quadruped: a 10 kg torso (0.5 x 0.3 x 0.1 m) on four legs,
    each a hip and a knee hinge (about y) under PD position servos (kp 400
    N m/rad, damping 5 N m s/rad), 0.2 m thigh and shank capsules (0.75 kg
    each), a sphere foot of ``foot_radius`` [m] (0.1 kg). Standing pose
    (hip 0.6 rad, knee -1.2 rad): feet under the hips, torso at ~0.36 m.
    The feet are the only geoms that touch the soil (``geoms="foot*"``).
    MuJoCo's implicitfast integrator: the servos' damping on the light
    shanks (~0.014 kg m² about the knee) is unstable explicitly."""
    legs = []
    for name, x, y in (("fl", 0.22, 0.17), ("fr", 0.22, -0.17),
                       ("hl", -0.22, 0.17), ("hr", -0.22, -0.17)):
        legs.append(f"""
    <body name="thigh_{name}" pos="{x} {y} 0">
      <joint name="hip_{name}" type="hinge" axis="0 1 0" range="-1.5 1.5" damping="2"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" mass="0.75" contype="0"
       conaffinity="0"/>
      <body name="shank_{name}" pos="0 0 -0.2">
        <joint name="knee_{name}" type="hinge" axis="0 1 0" range="-2.5 0.2" damping="2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.015" mass="0.75" contype="0"
         conaffinity="0"/>
        <geom name="foot_{name}" type="sphere" pos="0 0 -0.2" size="{foot_radius}" mass="0.1"/>
      </body>
    </body>""")
    act = "".join(f"""
    <position name="a_{j}_{n}" joint="{j}_{n}" kp="400" kv="5" ctrlrange="-2.5 2.5"/>"""
                  for n in ("fl", "fr", "hl", "hr") for j in ("hip", "knee"))
    # hip q, knee -2q: thigh and shank at +-q from vertical, feet under the hips
    q = 0.6
    h = 2 * 0.2 * math.cos(q) + foot_radius
    return f"""<mujoco model="quadruped"><compiler angle="radian"/>
  <option timestep="{timestep}" integrator="implicitfast"/>
  <worldbody>
  <body name="torso" pos="0 0 {h + 0.0005:.5f}">
    <freejoint/>
    <geom type="box" size="0.25 0.15 0.05" mass="10" contype="0" conaffinity="0"/>{"".join(legs)}
  </body></worldbody>
  <actuator>{act}
  </actuator>
  <keyframe><key name="stand" qpos="0 0 {h + 0.0005:.5f} 1 0 0 0 {" ".join([f"{q} {-2 * q}"] * 4)}"
   ctrl="{" ".join([f"{q} {-2 * q}"] * 4)}"/></keyframe>
</mujoco>""", h


def stand_quadruped(preset, *, cell=0.01, foot_radius=0.025, depth=DEPTH, ramp=RAMP,
                    hold=1.5):
    """The quadruped standing on ``preset`` under its servos, its weight
    taken over quasi-statically (an upward force on the torso removed over
    ``ramp`` s), then ``hold`` s. Returns: ``sinkage`` (4,) [m] of each
    foot's lowest point below the original surface, ``above`` [m] the
    lowest foot point's smallest height above the substratum over the run,
    ``load`` (4,) [N] the soil's vertical force on each foot at the end and
    ``peak`` (4,) [N] its largest over the run (the plastic soil keeps the
    sinkage of the largest load it carried), ``torso_drop``
    [m] how far the torso went down over the hold, ``vmax`` [m/s] the soil's
    fastest mass at the end, ``mass`` [kg]."""
    xml, h = quadruped_xml(foot_radius)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    soil = attach(m, d, preset=preset, cell=cell, terrain=_terrain.flat(depth=depth),
                  geoms="foot*", extent=(-0.45, 0.45, -0.35, 0.35))
    cm, st = soil.carpet.model, soil.carpet.state
    sub = float(cm.substratum.min())
    top0 = float(cm.rest_z[-1].max())
    mass = float(m.body_subtreemass[1])
    torso = m.body("torso").id
    feet = [m.geom(f"foot_{n}").id for n in ("fl", "fr", "hl", "hr")]
    n_ramp = int(round(ramp / m.opt.timestep))
    n = n_ramp + int(round(hold / m.opt.timestep))
    above = math.inf
    z_hold = None
    names = [f"foot_{n}" for n in ("fl", "fr", "hl", "hr")]
    peak = np.zeros(4)
    for k in range(n):
        d.xfrc_applied[torso, 2] = mass * _G * max(0.0, 1.0 - d.time / ramp)
        soil.step()
        low = min(d.geom_xpos[g, 2] for g in feet) - foot_radius
        above = min(above, low - sub)
        peak = np.maximum(peak, [soil.geom_wrench(nm)[2] for nm in names])
        if k == n_ramp:
            z_hold = float(d.xpos[torso, 2])
    sink = np.array([top0 - (d.geom_xpos[g, 2] - foot_radius) for g in feet])
    load = np.array([soil.geom_wrench(f"foot_{n}")[2] for n in ("fl", "fr", "hl", "hr")])
    return dict(sinkage=sink, above=above, load=load, peak=peak,
                torso_drop=z_hold - float(d.xpos[torso, 2]),
                vmax=float(np.abs(st.vel[:, -1]).max()), mass=mass)


# -------------------------------------------------------------------- suite
#: (radius [m], loads [N]) of the sphere feet; quick: the middle size only
SPHERES = ((0.015, (20.0, 40.0)), (0.025, (20.0, 40.0, 100.0)), (0.05, (40.0, 100.0)))


def run(preset, *, quick=False, progress=None):
    """The feet suite on ``preset``: sphere feet of 1.5-5 cm radius at
    20-100 N (the loads below Terzaghi's bearing capacity), a capsule lying
    and standing, and the quadruped (on the sand presets); sinkage against
    Bekker's cap integral and every foot above the substratum. Returns
    ``(checks, curves)``; nothing for a preset without Bekker parameters
    (``pulverulent``: no reference)."""
    if presets.bekker(preset) is None:
        return [], []
    p = presets.get(preset)
    say = progress or (lambda msg: None)
    checks, curves = [], []
    cell = 0.005 if p.k_phi > 5e7 else 0.01       # rigid: a patch of a few cells
    sizes = SPHERES[1:2] if quick else SPHERES
    for R, loads in sizes:
        xs, ys, yr = [], [], []
        # a foot smaller than 2.5 cm, buried to ~2 R on soft soil, needs cells
        # of R/6 (dry sand, 1.5 cm at 20 N: +36 % at 1 cm, +28 % at 5 mm,
        # +18 % at 2.5 mm)
        c = cell if R >= 0.025 else min(cell, R / 6.0)
        for W in loads:
            if W > bearing_capacity(R, p):
                continue                          # beyond failure: sinking is right
            ref = bekker_sphere_sinkage(W, R, preset)
            r = press_foot(p, "sphere", R, W, cell=c, extent=min(0.15, 200 * c))
            say(f"{preset} sphere R={R} W={W}: {r['sinkage'] * 1e3:.1f} mm "
                f"(Bekker {ref * 1e3:.1f})")
            case = f"sphere R={R * 100:g} cm, {W:g} N, cell {c * 100:g} cm"
            checks.append(Check("foot", case, preset, "sinkage [mm]", r["sinkage"] * 1e3,
                                ref * 1e3, SINKAGE_TOL, True, "Bekker over the sphere's cap"))
            checks.append(Check("foot", case, preset, "depth below the substratum [mm]",
                                max(0.0, -r["lowest"]) * 1e3, 0.0, 0.0, False,
                                "rigid substratum (never below)"))
            xs.append(W); ys.append(r["sinkage"] * 1e3); yr.append(ref * 1e3)
        if xs:
            curves.append(Curve(f"feet_{preset}", f"Sphere feet on {preset}", "load [N]",
                                "sinkage [mm]", f"sim R={R * 100:g} cm", tuple(xs), tuple(ys),
                                tuple(xs), tuple(yr), f"Bekker R={R * 100:g} cm"))
    if not quick:
        R, half, W = 0.02, 0.03, 40.0
        for kind in ("capsule_lying", "capsule_standing"):
            # searched to the soil's depth: a capsule standing on end is a
            # cylinder of radius R once z > R, and Bekker's columns under it
            # carry 40 N on snow at 207 mm, past 10 R (the default bound,
            # which gave inf)
            ref = (bekker_capsule_sinkage(W, R, half, preset, z_max=DEPTH)
                   if kind == "capsule_lying"
                   else bekker_sphere_sinkage(W, R, preset, z_max=DEPTH))
            r = press_foot(p, kind, R, W, cell=min(cell, 0.005), half=half, extent=0.1)
            say(f"{preset} {kind}: {r['sinkage'] * 1e3:.1f} mm (Bekker {ref * 1e3:.1f})")
            case = (f"{kind} R={R * 100:g} cm half {half * 100:g} cm, {W:g} N, "
                    f"cell {min(cell, 0.005) * 100:g} cm")
            # standing on end, past z = R, the capsule is a circular footing of
            # radius R at depth z: where Terzaghi's capacity there is below W
            # (snow: 35 N at Bekker's 207 mm), the footing fails and sinks,
            # whatever Bekker's columns say; the check is then that it does
            # not come to rest carrying W (1 = at rest, the soil's force
            # within 5 % of W)
            if kind == "capsule_standing" and W > bearing_capacity(R, p, min(ref, DEPTH)):
                rest = float(abs(r["load"] - W) <= 0.05 * W)
                checks.append(Check("foot", case, preset, "at rest carrying the load [1 = yes]",
                                    rest, 0.0, 0.0, False,
                                    "Terzaghi: beyond the bearing capacity at Bekker's depth, "
                                    "it sinks"))
                continue
            checks.append(Check("foot", case, preset, "sinkage [mm]", r["sinkage"] * 1e3,
                                ref * 1e3, SINKAGE_TOL, True, "Bekker over the capsule's cap"))
    # the quadruped where its feet stand in the soil (Bekker: a foot sinks less
    # than its diameter at a quarter of the weight); snow buries them (142 mm
    # at 40 N: the feet reach the rock, which holds them), rigid barely marks
    if p.k_phi < 5e7 and bekker_sphere_sinkage(16.4 * _G / 4, 0.025, preset) < 0.05:
        q = stand_quadruped(p)
        say(f"{preset} quadruped: sinkage {np.round(q['sinkage'] * 1e3, 1)} mm")
        for name, sink, W in zip(("front left", "front right", "hind left", "hind right"),
                                 q["sinkage"], q["peak"]):
            ref = bekker_sphere_sinkage(float(W), 0.025, preset)
            checks.append(Check("quadruped", f"{q['mass']:.1f} kg, 2.5 cm feet, cell 1 cm, "
                                f"{name} foot {W:.0f} N", preset, "foot sinkage [mm]",
                                float(sink) * 1e3, ref * 1e3, SINKAGE_TOL, True,
                                "Bekker over the sphere's cap at the foot's largest load"))
        checks.append(Check("quadruped", f"{q['mass']:.1f} kg, 2.5 cm feet", preset,
                            "depth below the substratum [mm]", max(0.0, -q["above"]) * 1e3,
                            0.0, 0.0, False, "rigid substratum (never below)"))
    return checks, curves
