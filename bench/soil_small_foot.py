"""A sphere pressed into the soil quasi-statically (its weight ramped in over
RAMP s by an upward push that fades, on a vertical slider), then held: its
sinkage against Bekker's pressure-sinkage law integrated over the sphere's
cap, the soil under it, and whether it ends below the substratum.

Two estimates: the parabolic cap (z - r^2/2R, capped at z = R: poor once the
sinkage nears the radius) and the sphere's true cap
(mjsoil.validation.feet.bekker_sphere_sinkage, the reference of the feet
suite and tests/test_feet.py).

python bench/soil_small_foot.py [preset] [radius m] [mass kg] [cell m] [resting]
"""
import math, sys
import mujoco, numpy as np
from mjsoil.cosim.coupler import attach
from mjsoil.soil import presets
from mjsoil.validation.feet import bekker_sphere_sinkage

preset = sys.argv[1] if len(sys.argv) > 1 else "dry_sand"
R = float(sys.argv[2]) if len(sys.argv) > 2 else 0.03
M = float(sys.argv[3]) if len(sys.argv) > 3 else 4.0
cell = float(sys.argv[4]) if len(sys.argv) > 4 else 0.01
resting = len(sys.argv) > 5 and sys.argv[5] == "resting"
RAMP, HOLD = 1.5, 1.0

xml = f"""<mujoco><option timestep="0.002"/><worldbody>
<body name="ball" pos="0 0 {R + 0.0005}"><joint name="z" type="slide" axis="0 0 1" damping="{0 if resting else 2 * M * 30}"/>
<geom type="sphere" size="{R}" mass="{M}"/></body></worldbody></mujoco>"""
m = mujoco.MjModel.from_xml_string(xml); d = mujoco.MjData(m)
soil = attach(m, d, preset=preset, cell=cell, extent=(-0.2, 0.2, -0.2, 0.2))
cm = soil.carpet.model; st = soil.carpet.state
sub = float(cm.substratum.min()); top0 = float(cm.rest_z[-1].max())
b = m.body("ball").id
W = M * 9.81


def bekker_sphere(W, R, p):
    """Sinkage z [m] of a sphere under load W: p(r) = (k_c/b + k_phi) (z - r^2/2R)^n
    over the contact disc of radius a = sqrt(2 R z), with b = a (Bekker's
    smaller plate dimension taken as the disc's radius)."""
    def load(z):
        a = math.sqrt(2 * R * z)
        k = p.k_c / a + p.k_phi
        r = np.linspace(0.0, a, 2001)
        w = np.clip(z - r * r / (2 * R), 0.0, None)
        return float(np.trapezoid(2 * math.pi * r * k * w ** p.n, r))
    lo, hi = 1e-7, R
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if load(mid) < W else (lo, mid)
    return mid

p = presets.get(preset)
bk = presets.bekker(preset)          # the terramechanics numbers (the carpet's own law differs)
zb = bekker_sphere(W, R, bk) if bk is not None else float("nan")
zt = bekker_sphere_sinkage(W, R, preset) if bk is not None else float("nan")
n = int(round((RAMP + HOLD) / m.opt.timestep))
vmax = 0.0; z_low = np.inf
for k in range(n):
    t = d.time
    if not resting:
        d.xfrc_applied[b, 2] = W * max(0.0, 1.0 - t / RAMP)
    soil.step()
    bottom = d.xpos[b, 2] - R
    z_low = min(z_low, bottom)
    v = np.sqrt((st.vel ** 2).sum(0))
    vmax = max(vmax, float(v.max())) if t > RAMP else vmax
    if k % 250 == 249 or k == n - 1:
        c = soil.carpet.contact["k"][-0] if False else None
        sink = top0 - bottom
        print(f"t={d.time:.2f} sinkage={sink * 1e3:.1f} mm (depth {(top0 - sub) * 1e3:.0f} mm) "
              f"below_substratum={max(0.0, sub - bottom) * 1e3:.2f} mm vmax={float(v.max()):.3f} "
              f"slip={st.slip.max():.4f} max|u_xy|={float(np.abs(st.u[:2]).max()) * 1e3:.1f} mm", flush=True)
print(f"{preset} R={R} M={M} cell={cell}: final sinkage {(top0 - (d.xpos[b, 2] - R)) * 1e3:.1f} mm, "
      f"Bekker (parabolic cap) {zb * 1e3:.1f} mm, (true cap) {zt * 1e3:.1f} mm, lowest {(top0 - z_low) * 1e3:.1f} mm, "
      f"below substratum {max(0.0, sub - z_low) * 1e3:.2f} mm, soil vmax after ramp {vmax:.3f} m/s")
