"""The speed-against-error report and attach(accuracy=) (issue #12 items 1-2).

The key test: on a wheel the table never saw (another radius, width and
load), the setting attach(accuracy=a) picks has a measured error, against a
fine reference run here, within a.
"""
from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from mjsoil.cosim import accuracy as acc
from mjsoil.cosim.coupler import attach
from mjsoil.tools import tradeoff as tr
from mjsoil.tools.cli import main
from mjsoil.validation import wheel as vw


def _rig(diameter=0.3, width=0.10, load=150.0, dt=vw.DT):
    rig = vw.Rig(diameter=diameter, width=width, load=load, wheel_mass=3.0)
    m = mujoco.MjModel.from_xml_string(vw.rig_xml(rig, driven=True))
    m.opt.timestep = dt
    return m, mujoco.MjData(m), rig


def _attach(accuracy, dt=vw.DT, **kw):
    m, d, rig = _rig(dt=dt)
    return attach(m, d, preset="dry_sand", dims=2, width=rig.width,
                  extent=(-0.5, 1.5), accuracy=accuracy, **kw)


def test_cli_quick_writes_its_files(tmp_path, capsys):
    rc = main(["tradeoff", "--quick", "--scenes", "wheel", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    for name in ("speed_vs_error.md", "tradeoff_runs.json", "accuracy_table.json",
                 "tradeoff_sinkage.png", "tradeoff_dp_per_load.png"):
        assert (tmp_path / name).is_file(), name
        assert f"wrote {tmp_path / name}" in out
    rows = json.loads((tmp_path / "tradeoff_runs.json").read_text())
    ok = [r for r in rows if r["ok"]]
    assert len(ok) == len(rows)
    ref = [r for r in rows if r["reference"]]
    assert len(ref) == 1 and ref[0]["error"] == 0.0
    # the runs measure something physical: the wheel sinks (Bekker's 25 mm
    # load, both arcs free to carry: 15-40 mm), the soil under it does not
    # reach the substratum, nothing runs away, and the coarse cells differ
    for r in ok:
        assert 0.015 < r["metrics"]["sinkage"] < 0.040, r["label"]
        assert r["soil"]["depth_left"] > 0.1
        assert r["soil"]["soil_speed"] < 5.0
        assert abs(r["metrics"]["slip"] - 0.2) < 0.02      # the servos hold 20 % slip
        assert r["cpu_s"] > 0 and r["sim_s"] > 0
    coarse = [r for r in ok if r["sweep"] == "cell" and not r["reference"]]
    assert coarse and all(r["error"] > 0 for r in coarse)
    md = (tmp_path / "speed_vs_error.md").read_text()
    assert "Cheapest setting within" in md and "| 5 % |" in md
    # a quick run never replaces the measured table beside the package
    assert json.loads((tmp_path / "accuracy_table.json").read_text())["cell"]["wheel"]


def test_looser_accuracy_picks_coarser_settings():
    m, d, rig = _rig()
    ids = [m.geom("wheel_geom").id]
    lo = acc.floor(acc.load_table())
    asks = [a for a in (0.05, 0.1, 0.2, 0.5) if a >= lo]
    picks = [acc.choose(a, m, ids) for a in asks]
    cells = [p["cell"] for p in picks]
    assert cells == sorted(cells) and cells[-1] > cells[0]
    for a, p in zip(asks, picks):
        assert p["expected_error"] <= a
        assert p["length_scale"] == pytest.approx(rig.radius)
    # the cell scales with the wheel: a wheel twice as large gets at least a
    # cell twice as large (within the two-digit rounding; its step, the same
    # in seconds, is finer against its slower dynamics sqrt(L/g) and leaves
    # the cell more of the budget), for the same accuracy
    m2, _, _ = _rig(diameter=0.6, width=0.1, load=150.0)
    p2 = acc.choose(asks[0], m2, [m2.geom("wheel_geom").id])
    assert p2["cell"] >= 0.9 * 2 * picks[0]["cell"]
    assert p2["terms"]["step"] <= picks[0]["terms"]["step"]


def test_explicit_settings_are_kept():
    soil = _attach(0.1, cell=0.013, margin_cells=3)
    rep = soil.report["accuracy"]
    assert soil.carpet.model.dx == pytest.approx(0.013)
    assert soil.margin == (3, 3)
    assert set(rep["kept"]) == {"cell", "margin_cells"}
    assert "kept" in rep["note"] and rep["cell"] == 0.013
    # and the stability bound still picks the substeps: never fewer
    plain = _attach(None, cell=0.013)
    assert soil.substeps >= plain.substeps
    with pytest.raises(ValueError, match="substeps"):
        acc.set_substeps(plain, plain.substeps - 1) if plain.substeps > 1 else \
            acc.set_substeps(plain, 0)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan"), "x"])
def test_bad_accuracy_is_refused(bad):
    with pytest.raises(ValueError, match="accuracy"):
        _attach(bad)


def test_accuracy_below_the_floor_is_refused():
    lo = acc.floor(acc.load_table())
    with pytest.raises(ValueError, match="valid range"):
        _attach(0.5 * lo)


def test_a_coarse_step_is_refused_and_never_changed():
    m, d, rig = _rig(dt=0.02)
    with pytest.raises(ValueError, match=r"timestep = 0.02 s is too coarse .* at most"):
        attach(m, d, preset="dry_sand", dims=2, width=rig.width, extent=(-0.5, 1.5),
               accuracy=0.2)
    assert m.opt.timestep == 0.02


def _errors(run, ref):
    e = {k: tr._rel(run["metrics"][k], v, ref["scales"].get(k))
         for k, v in ref["metrics"].items()}
    x, z = ref["profiles"]["rut_profile"]
    zo = np.interp(x, *run["profiles"]["rut_profile"])
    e["rut_profile"] = float(np.sqrt(np.mean((zo - np.asarray(z)) ** 2)) / np.abs(z).max())
    return e


@pytest.mark.parametrize("ask", [0.1, 0.2])
def test_chosen_setting_meets_its_accuracy_on_an_unseen_wheel(ask):
    """A 0.3 m wheel, 0.10 m wide, 150 N (the table's wheel: 0.5 m, 0.15 m,
    282 N) at 20 % slip: the setting chosen for ``ask`` against a 3 mm
    reference (finer than any cell the table measured on the wheel scene)."""
    if ask < acc.floor(acc.load_table()):
        pytest.skip(f"{ask} is below the table's floor")
    kw = dict(diameter=0.3, width=0.10, load=150.0)
    run = tr.scene_wheel(tr.Setting(accuracy=ask), quick=True, **kw)
    ref = tr.scene_wheel(tr.Setting(cell=0.003), quick=True, **kw)
    chosen = run["accuracy"]
    assert chosen["asked"] == ask and run["cell"] == pytest.approx(chosen["cell"], rel=0.02)
    assert chosen["length_scale"] == pytest.approx(0.15)
    e = _errors(run, ref)
    assert max(e.values()) <= ask, (chosen, e)
    # the soil itself: the reference wheel sinks and stays off the substratum
    assert 0.005 < ref["metrics"]["sinkage"] < 0.05
    assert ref["soil"]["depth_left"] > 0.1 and math.isfinite(ref["soil"]["soil_speed"])
