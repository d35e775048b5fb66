"""Tiled soil (issue #12.3): a dense window of whole tiles that follows the
bodies, the rest of the soil stored per touched tile (mjsoil/soil/tiles.py).

The reference is the dense grid itself, on the same scene and the same
nodes: a window shift only moves values, so the tiled run must give the
same bits (rover pose, every soil field, the stored tiles), not merely
round-off-close ones."""
import numpy as np
import pytest
import mujoco

from mjsoil.cosim import coupler as C
from mjsoil.cosim.coupler import attach
from mjsoil.soil import tiles as T
from mjsoil.soil.carpet import Carpet
from mjsoil.vehicles import controllers, rovers

CELL = 0.02
#: the tiled grid's nodes: 3 x 12 tiles from (-1, -1.5) [m] (the dense run
#: takes the same extent, so that both have the same nodes)
EXT = (-1.0, -1.0 + CELL * (12 * T.TILE - 1), -1.5, -1.5 + CELL * (3 * T.TILE - 1))


def _drive(storage, seconds, *, shift_at=None, shift=(0, 1), terrain="flat"):
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    soil = attach(m, d, preset="dry_sand", terrain=terrain, cell=CELL, extent=EXT,
                  storage=storage)
    if soil.tiles is not None:
        # every save at a shift checks that each tile the steps never marked
        # (and so neither scanned nor moved) is pristine, in every array
        soil.tiles.check_marks = True
    ctl = controllers.ConstantDrive(1.0)
    n = int(round(seconds / m.opt.timestep)) // 10
    for k in range(n):
        if shift_at is not None and k == shift_at:
            soil.shift_window(*shift)
        d.ctrl[:] = ctl(d.time, m, d)
        soil.step(10)
    return m, d, soil


@pytest.fixture(scope="module")
def runs():
    """rover4 at full throttle for 3 s (~2.3 m) on a 7.7 m x 1.9 m soil:
    dense; tiled with a window of no travel room (it shifts every tile,
    0.64 m); tiled with the default window and a shift forced at 2.4 s."""
    travel = C.WINDOW_TRAVEL
    C.WINDOW_TRAVEL = 0
    try:
        tiled = _drive("tiled", 3.0)
    finally:
        C.WINDOW_TRAVEL = travel
    # the default window (2 tiles of travel room), one shift forced mid-run
    forced = _drive("tiled", 3.0, shift_at=120, shift=(0, 1))
    dense = _drive("dense", 3.0)
    return dense, tiled, forced


def _soil_equal(dense_soil, tiled_soil):
    """Every stored field of every tile of the tiled soil (window and store)
    against the dense soil's same nodes, bit for bit; returns the deepest
    sinkage [m] and the most slip [m] seen."""
    t = tiled_soil.tiles
    ds = dense_soil.carpet.state
    dense = {n: getattr(ds, n) for n in ds.FIELDS}
    dense.update(cgeom=dense_soil.cgeom, st=dense_soil.st, ft=dense_soil.ft,
                 f_ext=dense_soil.carpet.f_ext, k=dense_soil.carpet.contact["k"])
    ts = t.tile
    sink = slip = 0.0
    for tj in range(t.grid[0] // ts):
        for ti in range(t.grid[1] // ts):
            got = t.tile_state(tj, ti)
            for name, a in got.items():
                ref = dense[name].reshape((-1,) + dense[name].shape[-2:])[
                    :, tj * ts:(tj + 1) * ts, ti * ts:(ti + 1) * ts]
                assert np.array_equal(a.view(np.uint8), np.ascontiguousarray(ref).view(np.uint8)), \
                    (name, tj, ti, np.abs(a - ref).max())
            sink = max(sink, float(-got["u"][2].min()))
            slip = max(slip, float(got["slip"].max()))
    return sink, slip


def test_tiled_drive_is_the_dense_one_bit_for_bit(runs):
    (md, dd, sd), (mt, dt, stl), _ = runs
    assert sd.report["storage"] == "dense" and stl.report["storage"] == "tiled"
    assert stl.report["grid"] == (sd.carpet.model.ny, sd.carpet.model.nx)
    assert stl.tiles.shape[1] < stl.tiles.grid[1]           # a window, not the grid
    # the rover went ~2 m: the window followed it by whole tiles
    assert dd.qpos[0] > 1.5
    assert stl.tiles.shifts >= 2 and stl.tiles.origin[1] > 0
    assert np.array_equal(dd.qpos, dt.qpos) and np.array_equal(dd.qvel, dt.qvel)
    assert np.array_equal(sd.wrench_body, stl.wrench_body)
    # the soil: every field of every tile, stored ones included; the rut is
    # there (a loaded wheel sinks mm, a driven one slips)
    sink, slip = _soil_equal(sd, stl)
    assert sink > 0.005 and slip > 0.0
    assert len(stl.tiles.records) > 0
    # the stored tiles hold the rut behind the rover (the sleeping masses'
    # velocities too: the dense soil keeps a mass's last velocity when its
    # domain leaves it, and so must the store)
    assert any(-stl.tiles.tile_state(*k)["u"][2].min() > 0.005 for k in stl.tiles.records)


def test_forced_shift_mid_run_changes_nothing(runs):
    (md, dd, sd), _, (mf, df, sf) = runs
    assert sf.tiles.shifts >= 1
    assert np.array_equal(dd.qpos, df.qpos) and np.array_equal(dd.qvel, df.qvel)
    _soil_equal(sd, sf)


def test_shift_refused_into_the_bodies():
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    soil = attach(m, d, cell=CELL, extent=EXT, storage="tiled")
    soil.step(100)
    assert soil.nrect > 0 and soil.tiles.origin == (0, 0)
    with pytest.raises(ValueError, match="within .* cells of the window's edge"):
        soil.shift_window(0, 1)
    with pytest.raises(ValueError, match="leaves the grid"):
        soil.tiles.shift(0, -1)


def test_height_on_window_stored_and_untouched_tiles(runs):
    """soil.height anywhere: the window, stored tiles and tiles never
    touched (the terrain's rest surface) give the dense carpet's bits."""
    (_, _, sd), (_, _, stl), _ = runs
    rng = np.random.default_rng(3)
    x = rng.uniform(EXT[0] - 0.5, EXT[1] + 0.5, 20000)   # past the edges too: clamped alike
    y = rng.uniform(EXT[2] - 0.5, EXT[3] + 0.5, 20000)
    t = stl.tiles
    i = np.clip(((x - EXT[0]) / CELL).astype(int), 0, t.grid[1] - 1) // t.tile
    j = np.clip(((y - EXT[2]) / CELL).astype(int), 0, t.grid[0] - 1) // t.tile
    rows, cols = t.tile_range()
    inw = np.isin(j, list(rows)) & np.isin(i, list(cols))
    stored = np.array([(a, b) in t.records for a, b in zip(j, i)])
    assert inw.sum() > 100 and stored.sum() > 100 and (~inw & ~stored).sum() > 100
    assert np.array_equal(stl.height(x, y), sd.height(x, y))
    # the rut behind the rover is in stored tiles: below the rest surface there
    assert (sd.height(x, y)[stored] < -0.005).any()


def test_render_height_field_on_tiles(runs):
    """The rendered height field of a tiled soil, laid over stored tiles,
    the window and untouched ones: the dense soil's heights there."""
    import dataclasses
    from mjsoil.tools import render
    (_, _, sd), (_, _, stl), _ = runs
    lay = dataclasses.replace(render.layout_for(sd.carpet.model, max_samples=120),
                              x0=EXT[0], x1=EXT[1], y0=EXT[2], y1=EXT[3])
    model = mujoco.MjModel.from_xml_string(render.scene_xml(rovers.load_xml("rover4"), lay))
    z = render.update_hfield(model, stl)
    ref = render.update_hfield(model, sd)
    h = render._hfield_id(model, render.HFIELD)
    g = render._hfield_geom(model, h)
    (hx, hy), (cx, cy) = model.hfield_size[h, :2], model.geom_pos[g, :2]
    xs = np.linspace(cx - hx, cx + hx, int(model.hfield_ncol[h]))
    ys = np.linspace(cy - hy, cy + hy, int(model.hfield_nrow[h]))
    assert np.array_equal(z, sd.height(*np.meshgrid(xs, ys)))
    # the dense field is resampled from the surface nodes, taking the grid's
    # edge value past it; the height query clamps 1e-6 of a cell inside it
    surf = sd.carpet.surface()
    step = max(np.abs(np.diff(surf, axis=0)).max(), np.abs(np.diff(surf, axis=1)).max())
    assert np.abs(z - ref).max() <= 1e-6 * step + 1e-15
    assert (z < -0.005).any()                              # the rut is drawn


def test_height_on_a_sloped_tiled_carpet():
    """Untouched and shifted tiles of a rolling terrain: the static arrays
    laid per tile are the dense grid's, bit for bit (normals from central
    differences across tile borders)."""
    ext = (0.0, CELL * (8 * T.TILE - 1), 0.0, CELL * (8 * T.TILE - 1))
    dense = Carpet("dry_sand", "ridges", extent=ext, cell=CELL)
    tc = T.tiled_carpet("dry_sand", "ridges", extent=ext, cell=CELL, focus=(1, 1.5, 1, 1.5),
                        reach=0.3)
    t = tc.tiles
    w = t.shape[0]
    assert t.shape == (w, w) and w < 8 * T.TILE and dense.model.const[24] == tc.model.const[24] == 0.0
    for shift in ((1, 0), (0, 2), (-1, 3), (3, -5)):
        t.shift(*shift)
        oj, oi = t.origin
        for name in ("rest_z", "substratum", "normal", "capacity", "floor"):
            a = getattr(dense.model, name)[..., oj:oj + w, oi:oi + w]
            assert np.array_equal(a, getattr(tc.model, name)), (name, shift)
        assert np.array_equal(dense.model.x[oi:oi + w], tc.model.x)
    xy = np.random.default_rng(1).uniform(0, ext[1], (2, 5000))
    assert np.array_equal(dense.height(*xy), tc.height(*xy))


def test_store_memory_per_touched_node(runs):
    """The store's real bytes (buffers and Python objects) per touched node
    of the tiles it holds, every tile of the run saved: <= 100 B (issue #12)."""
    _, (_, _, stl), _ = runs
    t = stl.tiles
    t.save_all()
    n = t.touched_nodes()
    b = t.store_bytes()
    assert n > 2000
    assert b / n <= 100.0, (b, n, b / n)
    # every record is one tile's touched nodes only
    assert all(len(r[0]) == t.tile * t.tile // 8 for r in t.records.values())


def test_reset_lays_the_window_back_pristine(runs):
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    travel = C.WINDOW_TRAVEL
    C.WINDOW_TRAVEL = 0
    try:
        soil = attach(m, d, cell=CELL, extent=EXT, storage="tiled")
    finally:
        C.WINDOW_TRAVEL = travel
    t = soil.tiles
    o0 = t.origin
    ctl = controllers.ConstantDrive(1.0)
    for _ in range(150):
        d.ctrl[:] = ctl(d.time, m, d)
        soil.step(10)
    assert t.shifts >= 1 and t.records
    soil.reset()
    assert t.origin == o0 and not t.records
    st = soil.carpet.state
    assert all(not getattr(st, f).any() for f in st.FIELDS)
    assert (soil.cgeom == -1).all()
    x = soil.carpet.model.x
    assert x[0] == EXT[0] + CELL * o0[1]


def test_storage_choice_and_bad_input():
    m = rovers.load_model("rover4")
    d = mujoco.MjData(m)
    with pytest.raises(ValueError, match="storage = 'sparse' is invalid"):
        attach(m, d, cell=CELL, extent=EXT, storage="sparse")
    with pytest.raises(ValueError, match="storage = 'tiled' needs dims = 3"):
        attach(m, d, cell=CELL, extent=EXT, storage="tiled", bulldozing=True)
    # auto: dense for a small grid, tiled for a 1 km x 1 km one (2.5e9 nodes,
    # which the dense check refuses on this machine)
    assert attach(m, d, cell=CELL, extent=EXT).report["storage"] == "dense"
    big = attach(m, d, cell=CELL, extent=(-500.0, 500.0, -500.0, 500.0))
    assert big.report["storage"] == "tiled"
    assert big.report["grid"] == (50016, 50016)
    ny, nx = big.report["tiles"]["window"]
    assert ny * nx < 1e6
    with pytest.raises(ValueError, match="too big"):
        attach(m, d, cell=CELL, extent=(-500.0, 500.0, -500.0, 500.0), storage="dense")


def test_env_observation_on_a_tiled_soil_after_a_shift():
    """The env on a tiled soil (100 m to the goal up a 3 deg slope at 1.5 cm:
    1.4e6 surface nodes, tiled by ``auto``): once its window has moved with
    the rover, the observation's height of the root over the rest surface
    and its height scan read the terrain where the rover is, not where the
    window was laid (the rest surface of a plane slope is the terrain's, to
    round-off; the scan: the soil's surface, at or below the terrain's, the
    terrain's own where untouched)."""
    from mjsoil.envs.rover_env import LooseSoilRoverEnv
    e = LooseSoilRoverEnv(task="traverse", terrain="slope:3", goal_distance=100.0, cell=0.015,
                          height_scan=True, height_scan_size=9, settle_time=0.2)
    try:
        e.reset(seed=0)
        ph = e.physics
        soil = ph.soil
        assert soil.report["storage"] == "tiled"
        x_before = float(soil.carpet.model.x[0])
        for _ in range(400):
            obs, *_ = e.step(np.ones(e.action_space.shape))
            if soil.tiles.shifts:
                break
        assert soil.tiles.shifts and soil.carpet.model.x[0] > x_before + 0.3
        d, root = ph.data, ph.info.root_body_id
        px, py, pz = d.xpos[root]
        terr = soil.carpet.model.terrain
        h = obs[e.observation_structure["height"]][0]
        assert abs(h - (pz - float(terr.surface(px, py)))) < 1e-9
        scan = obs[e.observation_structure["height_scan"]] + pz
        u, v = e._observe._scan_uv
        R = d.xmat[root]
        yaw = np.arctan2(R[3], R[0])
        xs = px + np.cos(yaw) * u - np.sin(yaw) * v
        ys = py + np.sin(yaw) * u + np.cos(yaw) * v
        ref = terr.surface(xs, ys)
        assert np.all(scan <= ref + 1e-9) and np.all(scan > ref - 0.05)
        # the scan's row farthest ahead (0.6 m): soil no wheel has reached
        ahead = u == u.max()
        assert np.all(np.abs(scan - ref)[ahead] < 1e-9)
        assert (scan < ref - 0.005).any()                 # the ruts under and behind it
    finally:
        e.close()
