"""The single-wheel rig of the validation battery (mjsoil.validation.wheel):
a real MuJoCo carriage + axle + wheel on the 2D soil, towed and driven at
prescribed slip, against Bekker's rolling wheel, compaction resistance and
Wong–Reece (issue #11, items 2 and 4). A fast subset on dry sand; the
targets the simulation does not meet yet are strict xfails that state the
measured gap (they turn into failures, to be promoted, once it closes)."""
import functools
import math

import pytest

from mjsoil import terramechanics as tm
from mjsoil.soil import presets
from mjsoil.validation import wheel
from mjsoil.validation.result import Check, Curve

PRESET = "dry_sand"
BK = presets.bekker(PRESET)


@functools.lru_cache(maxsize=None)
def _run(slip=None, passes=1, grousers=0):
    rig = wheel.rig_for(PRESET, grousers=grousers, grouser_height=0.02)
    return rig, wheel.run_wheel(PRESET, rig, slip, passes=passes)


def _wr(rig, slip, coefficients=None):
    """The suite's driven-wheel reference: Wong-Reece with c1 = 0 and Wong's
    c2 (wheel.wong_reece_coefficients; the textbook pair if given)."""
    c1, c2 = coefficients or wheel.wong_reece_coefficients(PRESET)
    return wheel.driven_reference(rig.load, rig.diameter, rig.width, slip, BK, c1, c2)


def _watch_soil(rig, o, slip):
    """The soil under the wheel stays sane: no mass faster than the rim can
    drag it plus its elastic rebound, never dug through, plastic slip
    bounded by the rim's travel."""
    rim = rig.speed / (1 - (slip if slip is not None else o.slip))
    assert o.soil_speed < wheel.soil_speed_bound(PRESET, rig, o, rim)
    assert o.depth_left > 0.2                     # of 0.30 m: far from the substratum
    assert o.soil_slip < max(1.0, rim / rig.speed) * rig.travel


def test_rig_holds_the_prescribed_speed_and_carries_the_load():
    rig, o = _run(0.3)
    assert o.speed == pytest.approx(rig.speed, rel=0.01)
    assert o.speed_spread < 0.02 * rig.speed
    assert o.slip == pytest.approx(0.3, abs=0.01)           # the spin servo holds ω
    assert o.vertical == pytest.approx(rig.load, rel=0.01)  # steady: the soil carries W
    # the carriage servo tows exactly what the soil pulls (steady, no inertia)
    assert -o.cart_force == pytest.approx(o.drawbar_pull, rel=0.02)
    _watch_soil(rig, o, 0.3)


@functools.lru_cache(maxsize=None)
def _run_rigid(slip, substeps_factor=1):
    rig = wheel.rig_for("rigid")
    return rig, wheel.run_wheel("rigid", rig, slip, substeps_factor=substeps_factor)


def test_rig_holds_its_speed_under_a_heavy_load():
    """The rigid preset's wheel carries 55.9 kN: the servos (gains per unit
    of load, wheel.SERVO_GAIN) still hold the carriage's speed and the
    spin (the old fixed gains let the carriage run 1.2-1.3 % fast at slip
    0.2-0.8 and the slip fall to 0.287 for 0.3)."""
    rig, o = _run_rigid(0.3)
    assert abs(o.speed / rig.speed - 1) < 1e-3 and o.speed_spread < 0.01 * rig.speed
    assert o.slip == pytest.approx(0.3, abs=1e-3)
    assert -o.cart_force == pytest.approx(o.drawbar_pull, rel=0.02)
    assert o.depth_left > 0.2 and o.soil_slip < rig.travel / 0.7


@pytest.mark.xfail(strict=True, reason="the coupler's soil substep (from its stability "
                   "bound: 7 per ms, the tangential spring at omega h = 1.58) does not resolve "
                   "the rigid preset's tangential contact: DP/W at slip 0.1 is 0.201 at it and "
                   "0.662 at 2x (and at 3x, and at 4x per 0.5 ms step); Wong-Reece 0.580")
def test_rigid_driven_wheel_converges_with_the_soil_substep():
    rig, o1 = _run_rigid(0.1)
    _, o2 = _run_rigid(0.1, substeps_factor=2)
    assert o1.drawbar_pull / rig.load == pytest.approx(o2.drawbar_pull / rig.load, abs=0.02)


def test_substeps_factor_is_checked():
    with pytest.raises(ValueError, match="substeps_factor = 0.5 is invalid"):
        wheel.run_wheel(PRESET, wheel.rig_for(PRESET), 0.1, substeps_factor=0.5)


def test_towed_wheel_motion_resistance_is_compaction_resistance():
    """A towed (free) wheel on a plastic soil that does not bulldoze pays
    Bekker's compaction resistance R_c = b k z^(n+1)/(n+1) at its own
    sinkage (the work of digging the rut per metre)."""
    rig, o = _run(None)
    z0 = tm.bekker_wheel_sinkage(rig.load, rig.diameter, rig.width, BK.n, BK.k_c, BK.k_phi)
    w_own = rig.load * (o.sinkage / z0) ** ((2 * BK.n + 1) / 2)
    rc = tm.compaction_resistance(w_own, rig.diameter, rig.width, BK.n, BK.k_c, BK.k_phi)
    assert -o.drawbar_pull == pytest.approx(rc, rel=0.10)
    _watch_soil(rig, o, None)


@pytest.mark.xfail(strict=True, reason="after the plastic-law recalibration of the presets "
                   "(static sinkage through the contact) the towed wheel turns slightly faster "
                   "than it moves: slip +0.023 (it was negative); a free rigid wheel on plastic "
                   "soil skids a little (Wong-Reece part II: the rim's shear changes sign ahead "
                   "of the bottom)")
def test_towed_wheel_skids_a_little():
    rig, o = _run(None)
    assert o.slip < 0


@pytest.mark.xfail(strict=True, reason="the normal calibration (helper static's): the towed "
                   "wheel sinks 21.8 mm against Bekker's rolling 25.0 mm (-13 %)")
def test_towed_wheel_sinks_as_bekkers_rolling_wheel():
    rig, o = _run(None)
    z0 = tm.bekker_wheel_sinkage(rig.load, rig.diameter, rig.width, BK.n, BK.k_c, BK.k_phi)
    assert o.sinkage == pytest.approx(z0, rel=0.10)


@pytest.mark.parametrize("slip", [0.1, 0.2])
def test_driving_torque_follows_wong_reece(slip):
    rig, o = _run(slip)
    assert o.torque == pytest.approx(_wr(rig, slip).torque, rel=0.20)
    _watch_soil(rig, o, slip)


@pytest.mark.parametrize("slip", [0.1, 0.3])
def test_drawbar_pull_follows_wong_reece(slip):
    """DP/W within the issue's ±0.05 of the reference, Wong-Reece with the
    peak under the axle at zero slip (c1 = 0, Bekker's rolling wheel, which
    item 1 holds the same soil to) and Wong's c2 = 0.32. Measured 0.028 /
    0.036 above it at slip 0.1 / 0.3."""
    rig, o = _run(slip)
    assert o.drawbar_pull / rig.load == pytest.approx(_wr(rig, slip).drawbar_pull / rig.load,
                                                      abs=0.05)


@pytest.mark.xfail(strict=True, reason="not the reference (issue #11 decision): with the "
                   "textbook c1 = 0.43 the zero-slip wheel sinks 31.9 mm against Bekker's 25.0 "
                   "(+28 %), which item 1's soil cannot; DP/W 0.048 / 0.193 against -0.048 / "
                   "0.068 at slip 0.1 / 0.3 (shown as info rows)")
@pytest.mark.parametrize("slip", [0.1, 0.3])
def test_drawbar_pull_follows_textbook_wong_reece(slip):
    rig, o = _run(slip)
    ref = _wr(rig, slip, wheel.wong_reece_textbook(PRESET))
    assert o.drawbar_pull / rig.load == pytest.approx(ref.drawbar_pull / rig.load, abs=0.05)


def test_reference_is_bekkers_rolling_wheel_at_zero_slip():
    """The driven reference's zero-slip wheel is item 1's: for every preset
    its sinkage is within item 1's 10 % of Bekker's rolling wheel (pressure
    over the front arc, bekker_wheel_sinkage_exact), while the textbook c1
    sinks the sands' wheels 23-28 % deeper. c2 is Wong's for all."""
    deeper = {}
    for name in presets.names():
        bk = presets.bekker(name)
        if bk is None:
            continue
        rig = wheel.rig_for(name)
        c1, c2 = wheel.wong_reece_coefficients(name)
        assert (c1, c2) == (0.0, tm.WONG_REECE_C2)
        front = tm.bekker_wheel_sinkage_exact(rig.load, rig.diameter, rig.width, bk.n, bk.k_c,
                                              bk.k_phi)
        args = (rig.load, rig.diameter, rig.width, 0.0, bk)
        assert wheel.driven_reference(*args, c1, c2).sinkage == pytest.approx(front, rel=0.10)
        textbook = wheel.driven_reference(*args, *wheel.wong_reece_textbook(name))
        deeper[name] = textbook.sinkage / front
    assert min(deeper[n] for n in ("dry_sand", "lete_sand", "sandy_loam", "lunar")) > 1.2


def test_skidding_reference_keeps_the_peak_at_the_bottom():
    """c1 + c2 s < 0 (a skidding wheel of the c1 = 0 reference) would put the
    peak behind the bottom, where the solver's arc ends: the reference keeps
    it at the bottom (Bekker's distribution, c1 = c2 = 0) and never changes
    a pair that is valid."""
    rig = wheel.rig_for(PRESET)
    args = (rig.load, rig.diameter, rig.width, -0.2, BK)
    with pytest.raises(ValueError, match="must lie in"):
        tm.wong_reece(*args, c1=0.0, c2=tm.WONG_REECE_C2)
    assert wheel.driven_reference(*args, 0.0, tm.WONG_REECE_C2) == tm.wong_reece(*args, c1=0.0,
                                                                                 c2=0.0)
    t1, t2 = wheel.wong_reece_textbook(PRESET)
    assert wheel.driven_reference(*args, t1, t2) == tm.wong_reece(*args, c1=t1, c2=t2)


@pytest.mark.parametrize("slip", [0.1, 0.3])
def test_drawbar_pull_follows_wong_reece_with_bekkers_distribution(slip):
    """Wong-Reece's solver with the maximum normal stress at the bottom at
    every slip (c1 = c2 = 0: Bekker's pressure over the whole front arc) is
    not the reference (that keeps Wong's c2) but brackets it: the simulated
    DP/W follows it too (measured 0.024 / 0.023 above it at slip 0.1 /
    0.3), so the gap to the textbook Wong-Reece is the empirical forward
    place of its peak (c1 = 0.43), not the shear."""
    rig, o = _run(slip)
    ref = tm.wong_reece(rig.load, rig.diameter, rig.width, slip, BK, c1=0.0, c2=0.0)
    assert o.drawbar_pull / rig.load == pytest.approx(ref.drawbar_pull / rig.load, abs=0.05)


def test_drawbar_pull_changes_sign_from_skid_to_slip():
    """Braked (slip -0.2) the soil holds the wheel back, driven at 0.3 it
    pulls: the sign change of Wong-Reece's curve, near zero slip."""
    rig, skid = _run(-0.2)
    _, drive = _run(0.3)
    assert skid.drawbar_pull < 0 < drive.drawbar_pull
    assert _wr(rig, -0.2).drawbar_pull < 0 < _wr(rig, 0.3).drawbar_pull
    assert skid.torque < 0 < drive.torque                  # braking, then driving


def test_sinkage_grows_with_slip():
    """Slip sinkage: the wheel digs in as it slips (the soil sheared under it
    is carried away), as Wong-Reece's sinkage grows with slip."""
    rig = _run(0.0)[0]
    z = [_run(s)[1].sinkage for s in (0.0, 0.3, 0.6)]
    assert z[0] < z[1] < z[2]
    assert _wr(rig, 0.0).sinkage < _wr(rig, 0.6).sinkage


def test_grousers_raise_traction():
    """Twelve 2 cm grousers on the rim pull more at the same slip: they
    carry ~1.2 of the ~10 masses in contact and push them back against
    their anchors. Measured +0.056 W at the coupler's soil substep; the gain
    is not converged in it (see wheel.DT: on LETE sand -0.012 W at it,
    +0.13 at 8x the substeps)."""
    rig, smooth = _run(0.3)
    _, gr = _run(0.3, grousers=12)
    assert gr.drawbar_pull > smooth.drawbar_pull
    assert gr.torque > smooth.torque


def test_multi_pass_each_pass_adds_less():
    """The same towed wheel 4 times over the same stretch: the rut deepens
    at a decreasing rate (the soil is pre-compacted; the hardening carpet
    has no multi-pass term of its own)."""
    rig, o = _run(None, passes=4)
    ruts = [0.0] + [rut for _, rut in o.passes]
    inc = [b - a for a, b in zip(ruts, ruts[1:])]
    assert all(x > 0 for x in inc)
    assert all(b < a for a, b in zip(inc, inc[1:]))
    sink = [s for s, _ in o.passes]
    assert sink[0] > sink[1]                # the wheel itself sits higher in a compacted rut


def test_suite_contract_quick():
    """``run(preset, quick=True)`` returns checks and curves as the battery
    expects (the report draws the curves), the references finite."""
    checks, curves = wheel.run(PRESET, quick=True)
    assert checks and all(isinstance(c, Check) for c in checks)
    assert all(math.isfinite(c.ref) for c in checks)
    assert {c.group for c in checks} >= {"towed wheel", "driven wheel", "grousers", "multi-pass"}
    assert curves and all(isinstance(c, Curve) for c in curves)
    dpw = next(c for c in curves if c.plot.endswith("_dpw"))
    assert len(dpw.x) == len(wheel.SLIPS_QUICK) and len(dpw.x_ref) > 10
    # the textbook c1 on the same plots: a dashed line, and info rows (not counted)
    for key in ("_dpw", "_torque", "_sinkage"):
        dashed = [c for c in curves if c.plot.endswith(key) and c.ref_style == "--"]
        assert len(dashed) == 1 and not dashed[0].x and "textbook" in dashed[0].ref_label
    info = [c for c in checks if c.group.startswith("driven wheel (info")]
    assert info and all(math.isinf(c.tol) for c in info)
    assert {c.metric for c in info} >= {"DP/W [-]", "torque [N m]", "sinkage [mm]"}


def test_bad_input():
    with pytest.raises(ValueError, match="load"):
        wheel.rig_xml(wheel.Rig(load=10.0, wheel_mass=5.0), driven=True)
    # no Bekker parameters, no reference: the suite has nothing to check
    assert wheel.run("pulverulent", quick=True) == ([], [])
