"""Static sinkage through the coupler's own contact (mjsoil.validation.static)
and the ``mjsoil validate`` command (mjsoil.validation.report).

Real MuJoCo rigs on a slide joint, soil laid by ``attach``, loaded
quasi-statically: plates against Bekker's ``p = (k_c/b + k_φ) zⁿ``, a wheel
pressed straight down against Bekker's pressure over both arcs, within the
10 % the issue's targets allow; the soil watched (at rest, above the
substratum, carrying the load)."""
import functools
import math
import sys
import types

import numpy as np
import pytest

from mjsoil import terramechanics as tm
from mjsoil.soil import calibration, presets
from mjsoil.tools import cli
from mjsoil.validation import report, static
from mjsoil.validation.result import Check, Curve


@functools.lru_cache(maxsize=None)
def _plate(name, shape, b, zs, cell=0.01):
    bk = presets.bekker(name)
    area = math.pi * b * b if shape == "disc" else b * static.STRIP_LENGTH
    loads = [float(bk.pressure(z, b)) * area for z in zs]
    return static._rig(name, shape, b, cell, loads=loads, length=static.STRIP_LENGTH)


DISC_Z = (0.01, 0.03)


@pytest.mark.parametrize("name", ["dry_sand", "clay"])
def test_disc_through_attach_follows_bekker(name):
    sink, speed, clear, force = _plate(name, "disc", 0.1, DISC_Z)
    np.testing.assert_allclose(sink, DISC_Z, rtol=static.TOL)
    assert clear > 0.0                               # nothing at the substratum
    assert np.abs(force).max() < 0.01                # the soil carries the load


@pytest.mark.parametrize("name", ["dry_sand", "clay"])
def test_soil_is_at_rest_under_a_settled_plate(name):
    sink, speed, clear, force = _plate(name, "disc", 0.1, DISC_Z)
    assert speed.max() < static.REST_SPEED


def test_strip_size_effect_follows_kc_over_b():
    """Clay's width term is strong (k_c/b = 0.38 k_φ at b = 5 cm): the
    narrower strip needs Bekker's larger pressure for the same sinkage."""
    bk = presets.bekker("clay")
    z = 0.02
    sinks = {b: _plate("clay", "strip2d", b, (z,))[0][0] for b in (0.05, 0.1)}
    for b, s in sinks.items():
        assert s == pytest.approx(z, rel=static.TOL)
    # pressure at equal sinkage from the local law p ∝ zⁿ
    q = {b: float(bk.pressure(z, b)) * (z / s) ** bk.n for b, s in sinks.items()}
    ref = (bk.k_c / 0.05 + bk.k_phi) / (bk.k_c / 0.1 + bk.k_phi)
    assert q[0.05] / q[0.1] == pytest.approx(ref, rel=static.TOL_SIZE)


@pytest.mark.parametrize("name", ["dry_sand", "lunar"])
def test_static_wheel_sinks_as_both_arcs_say(name):
    """A wheel pressed down carries on both arcs: Bekker's arc integral with
    contact="both" is the reference, and it sinks well less than the rolling
    closed form (front arc only)."""
    bk = presets.bekker(name)
    D, b, z = 0.5, 0.2, 0.02
    W = static._wheel_load(bk, z, D, b)
    z_both = tm.bekker_wheel_sinkage_exact(W, D, b, bk.n, bk.k_c, bk.k_phi, contact="both")
    assert z_both == pytest.approx(z, rel=1e-6)       # the load aims at the target
    sink, speed, clear, force = static._rig(name, "wheel", b, 0.02, loads=[W], diameter=D)
    assert sink[0] == pytest.approx(z_both, rel=static.TOL)
    assert sink[0] < 0.8 * tm.bekker_wheel_sinkage(W, D, b, bk.n, bk.k_c, bk.k_phi)
    assert speed.max() < static.REST_SPEED and clear > 0.0
    assert abs(force[0]) < 0.01


def test_plastic_law_leaves_room_for_the_elastic_give():
    """The anchors' plastic law plus the elastic give of anchor and contact
    is Bekker's total sinkage (to 1 % over 5-80 mm) on every preset."""
    for name in presets.names():
        bk = presets.bekker(name)
        if bk is None:
            continue
        p = presets.get(name)
        k_e = p.k_vert / (1 + 1 / calibration.CONTACT_STIFFNESS_RATIO)
        z = np.geomspace(0.005, 0.08, 20)
        pr = bk.k_phi * z ** bk.n
        total = (pr / p.k_phi) ** (1 / p.n) + pr / k_e
        np.testing.assert_allclose(total, z, rtol=0.01, err_msg=name)


def test_validate_cli_writes_the_report(tmp_path, capsys):
    rc = cli.main(["validate", "--presets", "dry_sand", "--suites", "static", "--quick",
                   "--out", str(tmp_path)])
    out = capsys.readouterr()
    md = (tmp_path / "validation.md").read_text()
    assert rc == 0, out.err
    assert f"wrote {tmp_path / 'validation.md'}" in out.out
    assert "## plate" in md and "## static wheel" in md and "**FAIL**" not in md
    assert "Summary:" in md and " 0 failed" in md
    pngs = sorted(tmp_path.glob("*.png"))
    assert pngs and all(f"({p.name})" in md for p in pngs)
    assert "static/dry_sand" in out.err                 # a progress line per case


def test_validate_lists_missing_suites_and_fails_on_a_failed_check(tmp_path, monkeypatch,
                                                                    capsys):
    fake = types.ModuleType("mjsoil.validation.fake")

    def run(preset, *, quick=False, progress=None):
        c = Check("fake group", "a case", preset, "x [m]", 1.2, 1.0, 0.1, reference="one")
        k = Curve("fake_plot", "fake", "x", "y", "sim", (0, 1), (0, 1.2), (0, 1), (0, 1), "ref")
        return [c], [k]

    fake.run = run
    broken = types.ModuleType("mjsoil.validation.broken")

    def crash(preset, *, quick=False, progress=None):
        raise RuntimeError("rig fell over")

    broken.run = crash
    monkeypatch.setitem(sys.modules, "mjsoil.validation.broken", broken)
    monkeypatch.setitem(sys.modules, "mjsoil.validation.fake", fake)
    monkeypatch.setattr("mjsoil.validation.SUITES", ("fake", "broken", "no_such_suite"))
    rc = cli.main(["validate", "--presets", "dry_sand", "--suites", "fake,broken,no_such_suite",
                   "--out", str(tmp_path)])
    out = capsys.readouterr()
    assert rc == 1
    md = (tmp_path / "validation.md").read_text()
    assert "not available: no_such_suite" in md
    assert "**FAIL**" in md and "+20.0%" in md and (tmp_path / "fake_plot.png").exists()
    assert "## broken (error)" in md and "RuntimeError: rig fell over" in md
    assert cli.main(["validate", "--suites", "nope", "--out", str(tmp_path)]) == 2
    assert report.load_suite("no_such_suite") is None
