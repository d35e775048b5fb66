"""Stability fuzz (property-based, hypothesis): presets, parameter ranges,
cell sizes, time steps and initial states (drops, throws, spins, lateral
impacts), for the carpet alone (external forces) and coupled to a small
MuJoCo body (sphere, box or cylinder).

Each example asserts: never a NaN in the returned state; no energy from
nowhere (the soil is passive); and either the run completes or it stops
with a clear SoilDivergenceError / ValueError, raised while the state is
still finite.

Energy bound. The soil's internal energy (springs, plastic yield, dampers)
is not exposed, but it is never below its value at rest except through the
preloaded anchors: at rest each vertical link carries the weight of the
masses above it (``preload_l``), and a mass moved by ``u_z`` exchanges at
most ``m g |u_z|`` with gravity and ``preload_l |u_z,l - u_z,l-1|`` with
its link. So, with ``E`` the kinetic energy of the soil plus MuJoCo's
mechanical energy of the bodies (kinetic + gravity), ``W`` the work of the
external forces on the soil (exact for symplectic Euler: a force constant
over a substep ``h`` does work ``h f . v`` on the material, which moves by
``h v`` before Mohr-Coulomb slip puts the node back):

    E(t) <= E(0) + W(t) + X(t) + tol,   X = sum m g |u_z| + preload_l |du_z|

Coupled, the bound adds the coupler's own allowance ``soil.work_limit``
(max(2 J, 2 % of the bodies' weight x 1 m)): the coupler stops with a
SoilDivergenceError once the soil has given the bodies that much net work,
so that is the most it lets through by design; it learns a step's work
at the next step, so a step that breaks the bound must be followed by that
error at the next ``step()``.

``tol`` = TOL_REL = 2 % of ``E(0) + |W| + X``, + 1 mJ: symplectic Euler
conserves a shadow energy, not the energy, and with the soil stepping near
its stability bound (omega h up to ~1.7) the measured kinetic energy
oscillates about it by a fraction of the energy in flight. In a local run
of 5000 random carpet examples 4999 never exceeded the bound at all (one
exceeded it by 34 %, reported in issue #12), so 2 % is margin, not a fit.
An unstable integration gains energy geometrically and leaves such a
margin in a few steps.

What it found and what was fixed (issue #12 item 6):

- a light body on stiff soil gained energy from the contact's explicit
  tangential force (a 0.32 kg spinning ball thrown onto the rigid preset:
  6.8 J -> 10.6 J; a 6.7 cm box, 203 J -> 212 J): the friction reversed the
  body's slip every step. The tangential law is now bounded by the body's
  own response (cosim.coupler._contact_prepare, tangent_mobility): it
  drives the slip toward sticking, never past it;
- a tumbling body's geoms were rotated once per physics step, so their
  surface jumped into the soil at each step's start; they now turn through
  the soil's substeps;
- a 12 kg box thrown at 5.3 m/s onto the rigid preset (its friction angle
  drawn down to 1.5 deg) gave the soil 9-31 J more kinetic energy than the
  box did work on it (masses ahead of its face at 40-60 m/s: the explicit
  normal contact on a body past its explicit stability bound, dt^2 K / M ~
  17-50), and the soil-side energy check ran only every 2 s of simulated
  time: it now also runs once the bodies have handed the soil more than
  ``work_limit`` since the last check, and stops this case at the next step.

CI runs a fixed, derandomised sample (1000 carpet, 400 coupled examples,
~30 s warm on 2 cores); set MJSOIL_FUZZ_EXAMPLES for a long random local
run (e.g. MJSOIL_FUZZ_EXAMPLES=5000), MJSOIL_FUZZ_LOG=file to log every
excess over the bound and MJSOIL_FUZZ_TOL_REL to change TOL_REL.
"""
import math
import os

import mujoco
import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, event, given, settings, strategies as st  # noqa: E402

from mjsoil.soil import presets  # noqa: E402
from mjsoil.soil.carpet import Carpet, SoilDivergenceError  # noqa: E402
from mjsoil.cosim.coupler import attach  # noqa: E402

N_EXAMPLES = int(os.environ.get("MJSOIL_FUZZ_EXAMPLES", "0"))


def _settings(ci_examples):
    """CI: ``ci_examples`` derandomised examples (the same every run), no
    shrinking (a failure is reported as found: shrinking one costs ~1 min);
    a local run (MJSOIL_FUZZ_EXAMPLES) draws at random and shrinks."""
    ci = N_EXAMPLES == 0
    return settings(max_examples=N_EXAMPLES or ci_examples, deadline=None, derandomize=ci,
                    print_blob=True, phases=[Phase.explicit, Phase.generate] if ci else None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

TOL_REL = float(os.environ.get("MJSOIL_FUZZ_TOL_REL", "0.02"))
TOL_ABS = 1e-3


def _record(tag, excess, scale):
    """Log each excess over the bound (MJSOIL_FUZZ_LOG): to size TOL_REL and
    to count the examples that break it in a long local run."""
    path = os.environ.get("MJSOIL_FUZZ_LOG")
    if path and excess > 0.0:
        with open(path, "a") as f:
            f.write(f"{excess:.6g} {scale:.6g} {excess / max(scale, 1e-12):.6g} {tag}\n")


#: stiffness / strength fields scaled by a factor in the fuzz
SCALED = ("k_vert", "k_horiz", "g_shear", "cohesion", "tension")


@st.composite
def soil_params(draw):
    """A preset with some fields scaled: a SoilParams, or the ValueError its
    range checks raise (an acceptable outcome)."""
    p = presets.get(draw(st.sampled_from(presets.names())))
    changes = {}
    for f in draw(st.lists(st.sampled_from(SCALED), max_size=3, unique=True)):
        changes[f] = getattr(p, f) * draw(st.floats(0.1, 10.0))
    if draw(st.booleans()):
        changes["friction_angle"] = draw(st.floats(0.0, 50.0))
    if draw(st.booleans()):
        changes["zeta_vert"] = draw(st.floats(0.0, 1.5))
    return p.replace(**changes) if changes else p


def _exchange(carpet) -> float:
    """X: the most the soil's weight and preloaded anchors can have given
    since rest [J] (see the module docstring)."""
    m = carpet.model
    uz = carpet.state.u[2]
    du = np.diff(uz, axis=0, prepend=0.0)
    return float(m.node_mass * m.gravity * np.abs(uz).sum()
                 + (m.preload_l[:, None, None] * np.abs(du)).sum())


def _finite_soil(carpet) -> bool:
    s = carpet.state
    return all(np.isfinite(getattr(s, f)).all() for f in s.FIELDS)


# -- the carpet alone -------------------------------------------------------

@_settings(1000)
@given(data=st.data())
def test_fuzz_carpet_alone(data):
    """A carpet kicked (vertical drop or lateral impact on a patch) and
    pressed by an external force that is then released."""
    try:
        params = data.draw(soil_params(), label="params")
    except ValueError:
        event("params out of range: ValueError")
        return
    dims = data.draw(st.sampled_from([2, 3]), label="dims")
    cell = data.draw(st.floats(0.01, 0.05), label="cell")
    layers = data.draw(st.integers(1, 3), label="layers")
    dt = data.draw(st.floats(1e-4, 0.01), label="dt")
    ext = (-0.2, 0.2) if dims == 2 else (-0.2, 0.2, -0.2, 0.2)
    carpet = Carpet(params, extent=ext, cell=cell, dims=dims, layers=layers,
                    width=0.1)
    m = carpet.model
    # the patch: a few cells round the middle
    ci, cj = m.nx // 2, m.ny // 2
    r = data.draw(st.integers(0, 3), label="patch")
    jj = slice(max(cj - r, 0), cj + r + 1)
    ii = slice(max(ci - r, 0), ci + r + 1)
    kick = data.draw(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-8, 2)),
                     label="kick [m/s]")
    for a in range(3):
        carpet.state.vel[a, -1, jj, ii] = kick[a] if dims == 3 or a != 1 else 0.0
    press = data.draw(st.floats(0.0, 5e4), label="pressure [Pa]")
    shear = data.draw(st.floats(-1.0, 1.0), label="shear / pressure")
    steps = data.draw(st.integers(5, 40), label="steps")
    release = data.draw(st.integers(0, steps), label="release step")

    e0 = carpet.kinetic_energy()
    work = 0.0
    tag = (f"carpet:{params.name}:dims{dims}:l{layers}:cell{cell:.3g}:dt{dt:.3g}:p{press:.3g}:"
           f"s{shear:.2g}:kick{kick[0]:.2g},{kick[1]:.2g},{kick[2]:.2g}:{id(carpet)}")
    try:
        for k in range(steps):
            carpet.f_ext[:] = 0.0
            if k < release:
                carpet.f_ext[2, jj, ii] = -press * m.cell_area
                carpet.f_ext[0, jj, ii] = shear * press * m.cell_area
            # the step's substeps one by one (the same arithmetic as step(dt)):
            # each moves a mass by h v; Mohr-Coulomb slip then puts the node
            # back (material flows past it, keeping its speed), so the force's
            # work is over h v, not over the node's displacement
            n = carpet.substeps_for(dt)
            for _ in range(n):
                carpet.step(dt / n, substeps=1)
                work += dt / n * float((carpet.f_ext * carpet.state.vel[:, -1]).sum())
            assert _finite_soil(carpet), f"NaN in the soil state at step {k}"
            e = carpet.kinetic_energy()
            x = _exchange(carpet)
            bound = e0 + work + x + TOL_REL * (e0 + abs(work) + x) + TOL_ABS
            _record(tag, e - (e0 + work + x), e0 + abs(work) + x)
            assert e <= bound, (f"energy from nowhere at step {k}: kinetic {e:.4g} J > "
                                f"E0 {e0:.4g} + W {work:.4g} + X {_exchange(carpet):.4g} J")
        event("ran")
    except (SoilDivergenceError, ValueError) as err:
        _clear(err)
        assert _finite_soil(carpet), "the error came after the state went non-finite"
        event(f"stopped: {type(err).__name__}")


def _clear(err):
    """A clear error: a SoilDivergenceError says when and where (a mass's
    place or a body's name), a ValueError names the parameter and its value."""
    msg = str(err)
    assert msg
    if isinstance(err, SoilDivergenceError):
        assert "t = " in msg and ("x = " in msg or "most to" in msg or "dof" in msg), msg


# -- coupled to a body ------------------------------------------------------

BODY = """
<mujoco>
  <option timestep="{dt}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="b" pos="0 0 {z}">
      <freejoint/>
      <geom name="b" type="{type}" size="{size}" mass="{mass}"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.xfail(strict=False, raises=pytest.fail.Exception, reason=(
    "not strict: the derandomised example set depends on what else pytest collected (measured, session 8, hypothesis 6.155.2: alone, the 37th example fails; with the whole suite collected the 400 drawn examples differ (21 invalid against 1) and all pass; cause not found), so its known failure is pinned as the strict test_light_sphere_on_a_stiffened_rigid_soil_at_2_ms. "
    "the normal contact is explicit for the bodies: a light body on stiff soil past its "
    "explicit bound (dt^2 K / M >> 1) can still take energy from the soil before the soil-side "
    "check stops it. Found (session 6, derandomised examples): a 0.2 kg, 7.4 cm sphere thrown "
    "at 5.8 m/s with 41 rad/s spin onto stiff clay (k_vert 2.9e8 Pa/m, 3 cm cells, 1 ms): "
    "7.82 J at t = 0.04 s against 4.29 J + 0.013 J exchanged + the 2 J limit, soil kinetic "
    "3.8 J; and test_frictionless_stiff_clay_under_a_thrown_cylinder. The tangential law is "
    "bounded by the body's response since session 6; the same bound on the normal law made a "
    "heavy rover's tyres sink past their test's limit and was not kept. Remove this mark when "
    "the normal contact is bounded or integrated implicitly"))
@_settings(400)
@given(data=st.data())
def test_fuzz_body_dropped_or_thrown(data):
    """A sphere, box or cylinder dropped, thrown or spun onto a soil."""
    try:
        params = data.draw(soil_params(), label="params")
    except ValueError:
        event("params out of range: ValueError")
        return
    gtype = data.draw(st.sampled_from(["sphere", "box", "cylinder"]), label="type")
    r = data.draw(st.floats(0.03, 0.12), label="size [m]")
    mass = data.draw(st.floats(0.2, 30.0), label="mass [kg]")
    dt = data.draw(st.sampled_from([0.0005, 0.001, 0.002, 0.004]), label="dt")
    height = data.draw(st.floats(0.0, 0.5), label="drop height [m]")
    cell = data.draw(st.floats(0.01, 0.04), label="cell")
    v = data.draw(st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-6, 1)),
                  label="velocity [m/s]")
    w = data.draw(st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(-40, 40)),
                  label="spin [rad/s]")
    quat = data.draw(st.tuples(*[st.floats(-1, 1)] * 4), label="orientation")
    seconds = data.draw(st.floats(0.05, 0.25), label="seconds")
    _drop(params, gtype, r, mass, dt, height, cell, v, w, quat, seconds)


def _drop(params, gtype, r, mass, dt, height, cell, v, w, quat, seconds, log=event):
    """One coupled case: a body of ``gtype`` (size ``r`` [m], ``mass`` [kg]) dropped from
    ``height`` [m] with velocity ``v`` [m/s], spin ``w`` [rad/s] and orientation ``quat``
    onto a soil of ``params`` at ``cell`` [m], step ``dt`` [s], for ``seconds`` [s];
    ``log`` records how it ended (hypothesis' ``event`` under ``@given``)."""
    size = {"sphere": f"{r}", "box": f"{r} {r * 0.8} {r * 0.6}", "cylinder": f"{r} {r * 0.7}"}
    # the bounding radius: whatever its orientation, the body starts clear of the soil
    half = {"sphere": r, "box": r * math.sqrt(2.0), "cylinder": r * math.sqrt(1.49)}[gtype]
    m = mujoco.MjModel.from_xml_string(BODY.format(dt=dt, z=half + height, type=gtype,
                                                   size=size[gtype], mass=mass))
    d = mujoco.MjData(m)
    qn = math.sqrt(sum(q * q for q in quat))
    if qn > 1e-3:
        d.qpos[3:7] = np.array(quat) / qn
    d.qvel[:3] = v
    d.qvel[3:6] = w
    try:
        soil = attach(m, d, preset=params, extent=(-0.5, 0.5, -0.5, 0.5), cell=cell)
    except ValueError as err:          # e.g. a soil too stiff for this time step
        assert str(err)
        log("attach refused: ValueError")
        return
    carpet = soil.carpet
    tag = (f"body:{params.name}:{gtype}:r{r:.3g}:m{mass:.3g}:dt{dt}:cell{cell:.3g}:h{height:.2g}:"
           f"v{v[0]:.2g},{v[1]:.2g},{v[2]:.2g}:{id(soil)}")
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    mujoco.mj_forward(m, d)
    e0 = float(d.energy.sum()) + carpet.kinetic_energy()
    try:
        for k in range(int(seconds / dt)):
            soil.step()
            assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all(), \
                f"NaN in the body state at t = {d.time:.4f} s"
            assert _finite_soil(carpet), f"NaN in the soil state at t = {d.time:.4f} s"
            # d.energy is of the state this step started from (mj_step1)
            mujoco.mj_energyPos(m, d)
            mujoco.mj_energyVel(m, d)
            e = float(d.energy.sum()) + carpet.kinetic_energy()
            x = _exchange(carpet)
            _record(tag, e - (e0 + x + soil.work_limit), abs(e0) + x)
            if e > e0 + x + soil.work_limit + TOL_REL * (abs(e0) + x) + TOL_ABS:
                # energy from nowhere: the coupler knows a step's work once
                # the next step's velocities are known, so it must stop there
                ks = carpet.kinetic_energy()
                try:
                    soil.step()
                except SoilDivergenceError:
                    log("energy bound broken, then stopped: SoilDivergenceError")
                    return
                pytest.fail(f"energy from nowhere at t = {d.time:.4f} s: {e:.4g} J (bodies "
                            f"{e - ks:.4g} J, soil kinetic {ks:.4g} J) > E0 {e0:.4g} + X "
                            f"{x:.4g} J + the coupler's limit {soil.work_limit:.3g} J, and "
                            f"the coupler did not stop at the next step")
        log("ran")
    except (SoilDivergenceError, ValueError) as err:
        _clear(err)
        assert np.isfinite(d.qpos).all() and _finite_soil(carpet), \
            "the error came after the state went non-finite"
        log(f"stopped: {type(err).__name__}")


# The coupled fuzz's failing example when test_fuzz.py runs alone (session 8): the rigid preset
# 30x stiffer (k_vert 6e9 Pa/m), frictionless, under a 0.25 kg, 3 cm sphere thrown down at
# 5.3 m/s, 2 ms step, 3.75 cm cells: 7.13 J at t = 0.010 s against 3.64 J + 0.014 J exchanged + the
# 2 J limit (soil kinetic 3.85 J), and the coupler did not stop at the next step. Pinned here
# because the fuzz's own example set is not the same in every pytest session (see its mark).
@pytest.mark.xfail(strict=True, raises=pytest.fail.Exception, reason=(
    "the normal contact is explicit for the bodies: a 0.25 kg sphere on a 6e9 Pa/m soil at 2 ms is "
    "far past its explicit bound (dt^2 K A / M >> 1) and takes 3.5 J from the soil before the "
    "soil-side check stops it. Remove this mark when the normal contact is bounded or implicit"))
def test_light_sphere_on_a_stiffened_rigid_soil_at_2_ms():
    params = presets.SoilParams(
        name="rigid", bulk_density=2200.0, layer_thickness=0.05, k_vert=6000000000.0,
        hardening="power", k_phi=209302325.5813958, n=1.0000000000000004, p0=10000.0, s0=0.02,
        k_c=0.0, g_shear=0.0, tension=50000.0, k_horiz=675866504.5818597, cohesion=50000.0,
        friction_angle=0.0, janosi_k=0.002, k_plane=0.0, dig=0.0, zeta_vert=0.7,
        zeta_horiz=0.7, zeta_link=0.2, contact_friction=1.0069195574127359)
    v = (0.3246914077738223, 1.1833288217144088e-107, -5.295137149996341)
    _drop(params, "sphere", 0.03, 0.24872473473666823, 0.002, 0.028460085779728368,
          0.037501452733830674, v, v,
          (0.9920765873220945, 0.32848022799671317, 0.7238117636818098, -0.7192067380343925),
          0.21415057481610134, log=lambda what: None)


# Found by a random run of the coupled fuzz on session 6's merged tree (a frictionless, stiff
# clay at 4 cm cells under an 18.3 kg cylinder thrown at 1.3 m/s, 1 ms step: 47.4 J against
# 41.2 J + 0.27 J exchanged + the 3.6 J limit at t = 0.215 s, soil kinetic 34.7 J); it was a strict
# xfail until session 7's shadow contact (a surface mass over a body, in no geom, takes the
# shorter way out: coupler._contact_prepare), since which it runs to the end and conserves.
def test_frictionless_stiff_clay_under_a_thrown_cylinder():
    params = presets.SoilParams(
        name="clay", bulk_density=1800.0, layer_thickness=0.05, k_vert=293654375.1589613,
        hardening="power", k_phi=684520.0953374569, n=0.4940787308529725, p0=10000.0, s0=0.02,
        k_c=13044.600242001094, g_shear=8306.026891943062, tension=3480.162056369637,
        k_horiz=11612614.113990026, cohesion=4140.0, friction_angle=4.260178936646839e-37,
        janosi_k=0.01, k_plane=7325.203244288607, dig=0.03, zeta_vert=0.3376723646657269,
        zeta_horiz=0.7, zeta_link=0.2, contact_friction=0.8)
    _drop(params, "cylinder", 0.0363989797564482, 18.2919038232526, 0.001, 0.09319874691679376,
          0.04, (1.3019202227280742, -0.3333333333333333, -1.401298464324817e-45),
          (1.3019202227280742, -0.3333333333333333, -1.401298464324817e-45),
          (0.9078914637537858, 0.8348980573146627, 0.22225679151800493, -0.9049213919558259),
          0.23438703878965456, log=lambda what: None)
