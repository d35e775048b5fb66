"""Static sinkage through the coupler's own contact (issue #11, item 1).

Real MuJoCo rigs: a rigid body on a vertical slide joint, the soil laid
under it by :func:`mjsoil.attach`, loaded quasi-statically. The body's mass
is the largest load over ``g``; an upward support force in
``data.xfrc_applied`` holds it and is taken away in ramps (each over
``RAMP`` s, then held at least ``HOLD`` s, on until the body is at rest), so that one run walks up the
virgin pressure–sinkage curve through several load levels. A dead load
dropped on plastic soil would sink up to ~2x deeper (energy balance), so the
ramps are slow and the slide joint has a light damper that does no work at
rest (set per load level). The sinkage is the original surface height (z = 0) minus the body's
bottom. The soil is watched too: at the end of every hold its fastest mass
must be at rest and no mass may be at or below the substratum.

- plates: discs (radius ``b``) and strips (width ``b`` across x, spanning
  the soil's whole y extent, whose free y borders make it plane strain)
  against Bekker's ``p = (k_c/b + k_φ) zⁿ`` (sinkage at the applied
  pressure); the size effect: the ratio of the two sizes' pressures at equal
  sinkage against Bekker's ``(k_c/b1 + k_φ)/(k_c/b2 + k_φ)``;
- rigid wheel (a cylinder, axis along y) pressed straight down: it carries
  on both arcs, so its reference is Bekker's pressure integrated over the
  symmetric arc (:func:`terramechanics.bekker_wheel_sinkage_exact`,
  ``contact="both"``); Bekker's rolling closed form (front arc only) is
  reported beside it for information. Cells 2 and 1 cm: the sinkage may
  change by less than 5 % when the cell halves.

The ``rigid`` preset (sub-millimetre sinkage, no Bekker range to check) is
left out.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import terramechanics as tm
from ..cosim.coupler import attach
from ..soil import presets
from .result import Check, Curve

#: [s] each load ramp (the support force taken away linearly) ...
RAMP = 1.5
#: ... then held at least this long [s] ...
HOLD = 0.6
#: ... and on until the body moves slower than this [m/s] ...
SETTLED_SPEED = 1e-4
#: ... or this long [s]
HOLD_MAX = 3.0
#: the slide joint's damper, as a fraction of sqrt(M k) with k = load / 1 cm
DAMPING = 1.0
#: physics timestep [s]
TIMESTEP = 0.002
#: relative tolerance of a sinkage against its Bekker reference
TOL = 0.10
#: relative tolerance of the sinkage change when the cell halves
TOL_CELL = 0.05
#: relative tolerance of the size-effect ratio against Bekker's
TOL_SIZE = 0.05
#: [m/s] the fastest soil mass at the end of a hold counts as at rest below this
REST_SPEED = 2e-3
#: target sinkages [m] of the plate load levels (pressures from Bekker)
PLATE_Z = (0.005, 0.01, 0.02, 0.035, 0.05)
PLATE_Z_QUICK = (0.01, 0.03)
#: (shape, size b [m], cell [m]): discs by radius, strips by width
PLATES = (("disc", 0.05, 0.01), ("disc", 0.1, 0.01), ("strip", 0.05, 0.01),
          ("strip", 0.1, 0.01), ("strip2d", 0.05, 0.01), ("strip2d", 0.1, 0.01))
#: [m] strip length along y (3D: the soil's y extent; 2D: the chain's width)
STRIP_LENGTH = 0.4
PLATES_QUICK = (("disc", 0.1, 0.01),)
#: rigid wheels: (D [m], b [m], the sinkages [m] their loads aim at)
WHEELS = ((0.2, 0.1, (0.005, 0.015, 0.04)), (0.5, 0.2, (0.005, 0.02, 0.06)),
          (1.0, 0.4, (0.01, 0.04, 0.08)))
WHEEL_CELLS = (0.02, 0.01)
WHEELS_QUICK = ((0.5, 0.2, (0.02,)),)
#: (b [m], cell [m]) of the 2D strip, and (D, b, cell) [m] of the wheel, run
#: again with their straight edges on node lines
ALIGNED_PLATE = (0.1, 0.01)
ALIGNED_WHEEL = (0.5, 0.2, 0.02)
#: [m] of soil around the body on each side
MARGIN = 0.15
EXCLUDED = {"rigid": "near-rigid ground: sub-millimetre sinkage, outside Bekker's 5-50 mm range"}


NOTES = """
Rigs: a body on a vertical slide joint (mass = largest load / g), an upward
support in `xfrc_applied` taken away in 1.5 s ramps, each level held until the
body is at rest (0.6-3 s); sinkage = original surface minus the body's bottom.
Plates: discs (radius b) and strips (width b, 0.4 m long, spanning the soil's
y extent so only the long edges count; on a 3D grid and on a 2D soil of that
width) against Bekker's `p = (k_c/b + k_phi) z^n` at the sinkage the pressure
was chosen for. Wheels pressed straight down carry on both arcs: the
reference is Bekker's pressure integrated over the symmetric arc
(`terramechanics.bekker_wheel_sinkage_exact(..., contact="both")`); the rolling
closed form (front arc only, what a towed wheel sinks) is shown as `info`,
30-65 % above. The soil is watched at the end of every hold: its fastest mass
(from its displacement over the last step) and the body at rest, nothing at the
substratum, the rig in equilibrium.

Straight edges are placed midway between node lines (the midpoint rule then
gives the footprint its true area; discs off-centre). A straight edge *on* a
node line would put that line's nodes on the body's side face, whose contact
normal is sideways; the contact gives them to the pressing face (bottom,
tread) by a half-open rule (the faces looking to -x, -y keep their plane's
nodes, the opposite ones leave them: `coupler._pressed_face`), so the
footprint keeps its true number of lines (before, one line was lost: a 0.1 m
2D strip sank +10 % on dry sand, +36 % on mud, the 0.5 m wheel +8 %). The
groups "edges on node lines" check it (a 0.1 m 2D strip at 1 cm cells, the
0.5 m x 0.2 m wheel at 2 cm cells, placed at the origin of a grid whose nodes
lie on multiples of the cell).

Known failures (not of this suite's making): the 3D strip carries only pi/4 of
Bekker's k_c/b (the 3D edge links' yield is scaled by pi/4 for every link:
right for a disc's staircase edge, weak for a grid-aligned one; the 2D strip
is exact), which shows where k_c/b matters (clay, LETE sand, mud, whose n = 0.2
turns 4 % of pressure into 20 % of sinkage); the soil at the border of the
adaptive active domain keeps moving at 4-17 mm/s under a settled wheel on the
stiffer presets (zero with a fixed margin of 8 cells: the border flickers);
mud's wheels sink 12-44 % less than the arc integral (clay's small ones up
to 17 % less): the edge links carry k_c on the whole perimeter of the contact
patch, its front and back arcs too (length 2 sqrt(D z), much shorter than b at
small sinkage), where Bekker's wheel takes k_c/b with the width only; with
k_c = 0 in soil and reference alike the same wheels are within -3..+4 % (mud)
and -2..+4 % (clay). Small, deep wheels (D = 0.2 m at 40 mm on LETE sand,
+31 %) sink more.

Presets left out: `rigid` (sub-millimetre sinkage, outside Bekker's 5-50 mm
range), `pulverulent` (exponential hardening, no Bekker parameters).
"""


def _presets_checked():
    return [n for n in presets.names() if presets.bekker(n) is not None and n not in EXCLUDED]


def _offset(b, cell):
    """Centre [m] that puts both edges of a width ``b`` [m] midway between
    node lines (nodes on multiples of ``cell`` [m]): the grid's midpoint rule
    then gives the footprint its true width. (A straight edge exactly on a
    node line keeps or leaves that line by the contact's half-open rule,
    ``coupler._pressed_face``: the true width too; the groups "edges on node
    lines" check it.)"""
    return cell * ((0.5 - 0.5 * b / cell) % 1.0)


def _mjcf(geom: str, mass: float, x0: float, y0: float, z0: float, damping: float) -> str:
    return f"""<mujoco model="static_rig">
  <option timestep="{TIMESTEP}" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="load" pos="{x0:.9g} {y0:.9g} {z0:.9g}">
      <joint name="slide" type="slide" axis="0 0 1" damping="{damping:.9g}"/>
      {geom}
      <inertial pos="0 0 0" mass="{mass:.9g}" diaginertia="1 1 1"/>
    </body>
  </worldbody>
</mujoco>"""


def _rig(preset, shape, b, cell, *, loads, length=None, diameter=None, dims=3,
         contact_stiffness=None, centre=None):
    """Build the rig and walk it through the load levels ``loads`` [N]:
    ``shape`` disc (radius ``b`` [m]), strip / strip2d (width ``b``, length
    ``length`` [m] along y, 3D soil or 2D soil of that width) or wheel
    (diameter ``diameter``, width ``b``); ``cell`` [m]; ``centre`` (x, y) [m]
    of the body (default: edges midway between node lines, see _offset);
    ``contact_stiffness`` [Pa/m] as in :func:`attach`.
    Returns (sinkage [m] at each level, fastest soil speed [m/s] at the end
    of each hold (or the body's, if faster), lowest clearance [m] of a soil
    mass above the substratum,
    the soil's vertical force on the body minus the load, over the largest
    load, at the end of each hold: the rig's residual force)."""
    W_max = float(max(loads))
    g = 9.81
    mass = W_max / g
    # the node grid lies on multiples of the cell (extent a whole number of
    # cells on each side of 0); straight edges go midway between node lines,
    # the disc's centre off the nodes (see _offset)
    if shape == "disc":
        hh = 0.02
        geom = f'<geom type="cylinder" size="{b:.9g} {hh}"/>'
        bottom = hh
        hx = hy = b + MARGIN
        xc, yc = 0.31 * cell, 0.17 * cell
    elif shape in ("strip", "strip2d"):
        hh = 0.02
        # the box is longer than the soil in y: its y ends lie past the soil's
        # free borders, so only its two long edges carry the k_c/b term
        geom = f'<geom type="box" size="{b / 2:.9g} {length:.9g} {hh}"/>'
        bottom = hh
        hx, hy = b / 2 + MARGIN, 0.5 * length
        xc, yc = _offset(b, cell), 0.0
    elif shape == "wheel":
        R = diameter / 2
        geom = f'<geom type="cylinder" size="{R:.9g} {b / 2:.9g}" euler="90 0 0"/>'
        bottom = R
        hx, hy = math.sqrt(2 * R * 0.1) + MARGIN, b / 2 + MARGIN
        xc, yc = 0.0, _offset(b, cell)
    else:
        raise ValueError(f"shape = {shape!r} is invalid: valid are disc, strip, wheel")
    if centre is not None:
        xc, yc = (float(c) for c in centre)
    hx = math.ceil(hx / cell) * cell
    hy = math.ceil(hy / cell) * cell
    ext = (-hx, hx, -hy, hy)
    if shape == "strip":
        ext = (-hx, hx, -hy + 0.5 * cell, hy - 0.5 * cell)
    width = None
    if shape == "strip2d":
        dims, width = 2, length
    # (the damper is set per load level below)
    damping = DAMPING * math.sqrt(mass * W_max / 0.01)
    model = mujoco.MjModel.from_xml_string(_mjcf(geom, mass, xc, yc, bottom, damping))
    data = mujoco.MjData(model)
    soil = attach(model, data, preset=preset, cell=cell, extent=ext, dims=dims, width=width,
                  contact_stiffness=contact_stiffness)
    bid = model.body("load").id
    n_ramp = int(round(RAMP / TIMESTEP))
    n_hold = int(round(HOLD / TIMESTEP))
    n_max = int(round(HOLD_MAX / TIMESTEP))
    car = soil.carpet
    floor = car.model.substratum
    sink, speed, force, body_speed = [], [], [], []
    clear = math.inf
    w_prev = 0.0
    for W in loads:
        # the damper against this level's contact stiffness (~W / 1 cm): one
        # sized for the largest load would make the small ones creep
        model.dof_damping[0] = DAMPING * math.sqrt(mass * W / 0.01)
        for s in range(1, n_ramp + n_max + 1):
            w = w_prev + (W - w_prev) * min(1.0, s / n_ramp)
            data.xfrc_applied[bid, 2] = W_max - w      # support: weight minus the load
            u0 = car.state.u[:, -1].copy()
            soil.step()
            # settled: held at least HOLD and the body at rest (or HOLD_MAX)
            if s >= n_ramp + n_hold and abs(float(data.qvel[0])) < SETTLED_SPEED:
                break
        w_prev = W
        sink.append(bottom - float(data.xpos[bid, 2]))
        # the masses' speed over the last physics step, from their displacement
        # (sleeping soil keeps the velocity it had when it fell asleep)
        du = car.state.u[:, -1] - u0
        speed.append(float(np.sqrt((du ** 2).sum(axis=0)).max()) / TIMESTEP)
        body_speed.append(abs(float(data.qvel[0])))
        force.append((float(soil.wrench_body[bid, 2]) - W) / W_max)
        clear = min(clear, float((car.surface() - floor).min()))
    return (np.array(sink), np.maximum(np.array(speed), np.array(body_speed)), clear,
            np.array(force))


def _say(progress, msg):
    if progress is not None:
        progress(msg)


def _watch(checks, group, case, preset, speed, clear, force):
    """The soil at the end of the holds: at rest, above the substratum, and
    carrying the load."""
    checks.append(Check(group, case, preset, "fastest soil mass or body [m/s]",
                        float(speed.max()), 0.0, REST_SPEED, rel=False,
                        reference="at rest after each hold"))
    checks.append(Check(group, case, preset, "(soil force - load) / largest load [-]",
                        float(np.abs(force).max()), 0.0, 0.01, rel=False,
                        reference="static equilibrium"))
    checks.append(Check(group, case, preset, "clearance above substratum [m]",
                        float(clear > 0.0), 1.0, 0.0, rel=False,
                        reference="never at or below the substratum (1 = above)"))


def plates(preset, *, quick=False, progress=None):
    bk = presets.bekker(preset)
    checks, curves = [], []
    zs = PLATE_Z_QUICK if quick else PLATE_Z
    at_z = {}
    for shape, b, cell in (PLATES_QUICK if quick else PLATES):
        length = STRIP_LENGTH if shape != "disc" else None
        area = math.pi * b * b if shape == "disc" else b * STRIP_LENGTH
        p = [float(bk.pressure(z, b)) for z in zs]
        loads = [pi * area for pi in p]
        _say(progress, f"static/{preset}: {shape} b={b} m, {len(loads)} loads, cell {cell} m")
        sink, speed, clear, force = _rig(preset, shape, b, cell, loads=loads, length=length)
        name = {"disc": f"disc r={b:g} m", "strip": f"strip b={b:g} m (3D)",
                "strip2d": f"strip b={b:g} m (2D soil)"}[shape]
        for z_ref, pi, z in zip(zs, p, sink):
            checks.append(Check("plate", f"{name}, {pi / 1e3:.3g} kPa, cell {cell * 100:g} cm",
                                preset, "sinkage [mm]", 1e3 * z, 1e3 * z_ref, TOL,
                                reference="Bekker plate law"))
        _watch(checks, "plate", f"{name}, cell {cell * 100:g} cm", preset, speed, clear, force)
        zz = np.linspace(0.0, max(zs) * 1.1, 60)
        curves.append(Curve(f"plate_{preset}", f"plates through attach, {preset}",
                            "sinkage [mm]", "pressure [kPa]", f"{name} (sim)",
                            tuple(1e3 * sink), tuple(np.array(p) / 1e3),
                            tuple(1e3 * zz), tuple(bk.pressure(zz, b) / 1e3),
                            f"{name} Bekker"))
        at_z[(shape, b)] = (sink, np.array(p))
    if not quick:
        # the same plate with its edges on node lines (a body placed at round
        # coordinates on a grid of round cells: the common case)
        b, cell = ALIGNED_PLATE
        p = [float(bk.pressure(z, b)) for z in zs]
        _say(progress, f"static/{preset}: strip2d b={b} m on node lines, cell {cell} m")
        sink, speed, clear, force = _rig(preset, "strip2d", b, cell, loads=[pi * b * STRIP_LENGTH
                                         for pi in p], length=STRIP_LENGTH, centre=(0.0, 0.0))
        for z_ref, pi, z in zip(zs, p, sink):
            checks.append(Check("plate, edges on node lines",
                                f"strip b={b:g} m (2D soil), {pi / 1e3:.3g} kPa, cell {cell * 100:g} cm",
                                preset, "sinkage [mm]", 1e3 * z, 1e3 * z_ref, TOL,
                                reference="Bekker plate law"))
    # the size effect at equal sinkage: pressures interpolated in log-log
    for shape in ("disc", "strip", "strip2d"):
        sizes = sorted(b for s, b in at_z if s == shape)
        if len(sizes) < 2:
            continue
        b1, b2 = sizes[0], sizes[-1]
        z_star = 0.02
        (z1, p1), (z2, p2) = at_z[(shape, b1)], at_z[(shape, b2)]
        q1 = math.exp(np.interp(math.log(z_star), np.log(z1), np.log(p1)))
        q2 = math.exp(np.interp(math.log(z_star), np.log(z2), np.log(p2)))
        ref = (bk.k_c / b1 + bk.k_phi) / (bk.k_c / b2 + bk.k_phi)
        checks.append(Check("plate size effect", f"{shape} b={b1:g}/{b2:g} m at 20 mm", preset,
                            "pressure ratio [-]", q1 / q2, ref, TOL_SIZE,
                            reference="Bekker (k_c/b1 + k_phi)/(k_c/b2 + k_phi)"))
    return checks, curves


def wheels(preset, *, quick=False, progress=None):
    bk = presets.bekker(preset)
    checks, curves = [], []
    cells = WHEEL_CELLS[:1] if quick else WHEEL_CELLS
    for D, b, zs in (WHEELS_QUICK if quick else WHEELS):
        # loads whose both-arc sinkage is the target: the arc integral at z
        loads = [_wheel_load(bk, z, D, b) for z in zs]
        by_cell = {}
        for cell in cells:
            _say(progress, f"static/{preset}: wheel D={D} b={b} m, {len(loads)} loads, "
                           f"cell {cell} m")
            sink, speed, clear, force = _rig(preset, "wheel", b, cell, loads=loads, diameter=D)
            by_cell[cell] = sink
            name = f"wheel D={D:g} b={b:g} m"
            for W, z in zip(loads, sink):
                z_both = tm.bekker_wheel_sinkage_exact(W, D, b, bk.n, bk.k_c, bk.k_phi,
                                                       contact="both")
                z_roll = tm.bekker_wheel_sinkage(W, D, b, bk.n, bk.k_c, bk.k_phi)
                checks.append(Check("static wheel", f"{name}, W={W:.4g} N, cell {cell * 100:g} cm",
                                    preset, "sinkage [mm]", 1e3 * z, 1e3 * z_both, TOL,
                                    reference="Bekker, both arcs (pressed down)"))
                checks.append(Check("static wheel (info: rolling closed form)",
                                    f"{name}, W={W:.4g} N, cell {cell * 100:g} cm", preset,
                                    "sinkage [mm]", 1e3 * z, 1e3 * z_roll, math.inf,
                                    reference="Bekker closed form (rolling, front arc)"))
            _watch(checks, "static wheel", f"{name}, cell {cell * 100:g} cm", preset, speed,
                   clear, force)
            WW = np.geomspace(min(loads) * 0.7, max(loads) * 1.2, 30)
            zref = [tm.bekker_wheel_sinkage_exact(w, D, b, bk.n, bk.k_c, bk.k_phi,
                                                  contact="both") for w in WW]
            curves.append(Curve(f"static_wheel_{preset}", f"static rigid wheels, {preset}",
                                "load [N]", "sinkage [mm]",
                                f"D={D:g} b={b:g} m, cell {cell * 100:g} cm (sim)",
                                tuple(loads), tuple(1e3 * sink), tuple(WW),
                                tuple(1e3 * np.array(zref)), f"D={D:g} b={b:g} m both-arc Bekker"))
        if not quick and (D, b) == ALIGNED_WHEEL[:2]:
            cell = ALIGNED_WHEEL[2]
            _say(progress, f"static/{preset}: wheel D={D} b={b} m on node lines, cell {cell} m")
            sink = _rig(preset, "wheel", b, cell, loads=loads, diameter=D, centre=(0.0, 0.0))[0]
            for W, z in zip(loads, sink):
                z_both = tm.bekker_wheel_sinkage_exact(W, D, b, bk.n, bk.k_c, bk.k_phi,
                                                       contact="both")
                checks.append(Check("static wheel, edges on node lines",
                                    f"wheel D={D:g} b={b:g} m, W={W:.4g} N, cell {cell * 100:g} cm",
                                    preset, "sinkage [mm]", 1e3 * z, 1e3 * z_both, TOL,
                                    reference="Bekker, both arcs (pressed down)"))
        if len(by_cell) == 2:
            coarse, fine = by_cell[cells[0]], by_cell[cells[1]]
            for W, zc, zf in zip(loads, coarse, fine):
                checks.append(Check("static wheel convergence",
                                    f"wheel D={D:g} b={b:g} m, W={W:.4g} N, "
                                    f"cell {cells[0] * 100:g} vs {cells[1] * 100:g} cm",
                                    preset, "sinkage [mm]", 1e3 * zc, 1e3 * zf, TOL_CELL,
                                    reference="the same at half the cell"))
    return checks, curves


def _wheel_load(bk, z, D, b):
    """Load [N] that Bekker's pressure over both arcs carries at sinkage z [m]."""
    r = 0.5 * D
    th1 = math.acos(1.0 - z / r)
    th, w = np.polynomial.legendre.leggauss(200)
    th = 0.5 * th1 * (th + 1.0)
    w = 0.5 * th1 * w
    k = bk.k_c / b + bk.k_phi
    sigma = k * (r * (np.cos(th) - math.cos(th1))) ** bk.n
    return float(2.0 * b * r * np.sum(w * sigma * np.cos(th)))


def run(preset, *, quick=False, progress=None):
    """The static suite on ``preset``: ``(checks, curves)`` (see module doc).
    Presets without Bekker parameters, and ``rigid``, return nothing."""
    if preset not in _presets_checked():
        return [], []
    c1, k1 = plates(preset, quick=quick, progress=progress)
    c2, k2 = wheels(preset, quick=quick, progress=progress)
    return c1 + c2, k1 + k2
