"""Sparse, unbounded soil: a dense window on a grid of tiles (issue #12.3).

The carpet's kernel and the coupler step dense arrays over active domains
(the rest sleeps). A tiled soil keeps that: its :class:`~mjsoil.soil.carpet.Carpet`
is a dense *window* of whole tiles (:data:`TILE` x :data:`TILE` nodes) of a
grid that may be as large as the terrain function reaches; everything
outside the window lives in a :class:`TileStore`, one compact record per
tile whose state differs from the pristine soil's. A tile never touched
costs nothing: its static arrays (rest heights, normals, capacity) are laid
again from the terrain function when it enters the window
(:func:`mjsoil.soil.carpet.lay_nodes`: the same bits as a dense grid).

When the bodies near the window's edge, the window shifts by whole tiles
(:meth:`TileStore.shift`): leaving tiles are saved, the rest of the window
moves by the same whole number of nodes, entering tiles are loaded (or laid
pristine). Every array the window holds moves: the carpet's state, its
external forces and contact arrays, and the arrays its owner registered
(the coupler's contact memory, :meth:`TileStore.register`); the owner moves
its own index-based state (domains, boxes) by :attr:`TileStore.last_shift`.
The owner's compiled step marks the tiles it writes (the coupler: its
footprints and active domains, :meth:`TileStore.use_marks`): a tile never
marked holds pristine soil, and a shift neither scans, saves nor moves it
(only the rut's tiles cost a shift anything but the terrain's laying).
Since a shift moves values and never computes any, a run with shifts gives
the same bits as the dense grid on the same scene (tests/test_tiles.py).

A record keeps, for its tile's *touched* nodes only (those whose state
differs from the pristine soil's), the fields that are not pristine at any
of them, byte-shuffled and deflated (zlib) without loss. Dropped: the
fields that are pristine at every touched node of the tile (most often the
excavation, the tension offsets of a dry soil), the hardening variable
``H`` where it is exactly ``H(S)`` (checked bit for bit at saving), and the
contact arrays that a released contact leaves stale and nothing reads while
its stiffness is 0 (normal, viscosity, penetration, normal speed, force).

Limits: 3D only; no refinement surface, bulldozing or ``snapshot()`` (their
arrays do not follow the window: ``attach`` refuses them with
``storage="tiled"``); the window's guard assumes a body moves less than 2
cells per physics step (20 m/s at 2 cm and 2 ms); the bodies must stay
within the window less its guards (else a clear SoilDivergenceError); code
that keeps the window's node coordinates across steps sees where the window
was (read them from the carpet's model each time, as the env's
``RoverPhysics.grid`` does: its arrays change in place).

A shift costs what the rut costs: the marked tiles leaving are saved, the
marked ones staying moved; on one level, equally deep terrain (the entering
nodes sample the window's own surface and depth) the model's arrays are
neither moved nor laid (the same bits everywhere). rover4 at 0.8 m/s on
dry sand at 2 cm: a shift per ~2060 steps, ~11 ms CPU under load, ~5 us
a step, and the 1 km drive costs what the same drive on a dense grid does
(bench/bench_terrain_size.py).
The energy balance of the coupler counts the soil that leaves and enters
the window tile by tile (the elastic energy of the links across tile edges
at rest, micro-joules, is left out).
"""
from __future__ import annotations

import math
import sys
import time
import zlib

import numpy as np

from .._numba import njit
from . import _carpet_kernel as K
from . import carpet as _carpet

#: nodes along a tile's side
TILE = 32
#: zlib level of the records (1: the fastest)
ZLIB_LEVEL = 1
#: the lowest bytes of each stored value kept raw, not deflated (mantissa
#: noise, that deflates little): 2 cuts a shift's saving time 8.0 -> 5.4 ms
#: for 67 instead of 62 B per touched node (4: 4.9 ms, 72 B; a 1 km drive's
#: first 12 shifts after 6 s, rover4); 0: all deflated, the smaller store
RAW_BYTES = 2
#: the carpet's own arrays, and what a pristine soil holds in them: stored
#: in the records (True) or stale where they matter not (False, see above)
_CARPET_PLANES = (("f_ext", 0.0, True), ("k", 0.0, True), ("n", 0.0, False),
                  ("c", 0.0, False), ("pen", 0.0, False), ("vn", 0.0, False),
                  ("f", 0.0, False))
#: window arrays whose values are rewritten before they are read (dbest:
#: the contact search's marks) or stay pristine (bias: the refinement's
#: weight, off with tiles): laid pristine, not moved
_UNMOVED = ("dbest", "bias")
#: the model's arrays laid from the terrain (moved with the window, laid anew
#: where tiles enter it)
_MODEL_PLANES = ("rest_z", "substratum", "normal", "capacity", "floor")


@njit
def _move(a, dj, di, fill, refill):
    """``a[:, j, i] = a[:, j + dj, i + di]`` in place, in one pass (rows and
    columns walked so that nothing is read after it was overwritten); the
    nodes left with nothing to take become ``fill`` where ``refill``."""
    k, ny, nx = a.shape
    c0 = max(-di, 0); c1 = nx - max(di, 0)        # columns that take a value
    for q in range(k):
        for jj in range(ny):
            j = jj if dj >= 0 else ny - 1 - jj
            js = j + dj
            if 0 <= js < ny:
                if di >= 0:
                    for i in range(c0, c1):
                        a[q, j, i] = a[q, js, i + di]
                else:
                    for i in range(c1 - 1, c0 - 1, -1):
                        a[q, j, i] = a[q, js, i + di]
                if refill:
                    for i in range(0, c0):
                        a[q, j, i] = fill
                    for i in range(c1, nx):
                        a[q, j, i] = fill
            elif refill:
                for i in range(nx):
                    a[q, j, i] = fill


@njit
def _touched(a, r0, c0, t, fill, mask):
    """Marks in ``mask`` (t, t) the nodes of the tile at window row ``r0``,
    column ``c0`` whose value in ``a`` (k, ny, nx) is not ``fill``; returns
    how many of the tile's values are not."""
    n = 0
    for q in range(a.shape[0]):
        for j in range(t):
            for i in range(t):
                nz = a[q, r0 + j, c0 + i] != fill
                mask[j, i] |= nz
                n += nz
    return n


@njit
def _touched_block(a, r0, c0, t, fill, mask, cnt, sel):
    """Marks in ``mask`` (rows, cols) the nodes of the window block from row
    ``r0``, column ``c0`` whose value in ``a`` (k, ny, nx) is not ``fill``;
    ``cnt`` (tile rows, tile cols) += 1 for each tile with any; only the
    tiles where ``sel`` (tile rows, tile cols) (the others are pristine)."""
    nr, nc = cnt.shape
    for q in range(a.shape[0]):
        for tr in range(nr):
            for tc in range(nc):
                if not sel[tr, tc]:
                    continue
                # a count first (a reduction that vectorises): most tiles
                # leaving the window are pristine, and need no mask
                nz = 0
                for j in range(tr * t, tr * t + t):
                    for i in range(tc * t, tc * t + t):
                        nz += a[q, r0 + j, c0 + i] != fill
                if nz == 0:
                    continue
                cnt[tr, tc] += 1
                for j in range(tr * t, tr * t + t):
                    for i in range(tc * t, tc * t + t):
                        mask[j, i] |= a[q, r0 + j, c0 + i] != fill


@njit
def _move_tiles(a, dtj, dti, t, fill, marks):
    """``a[:, j, i] = a[:, j + dtj t, i + dti t]`` in place, tile by tile,
    for the tiles of ``a`` (k, ny, nx) that change: a tile marked in
    ``marks`` (ny / t, nx / t; those not marked hold ``fill`` at every node)
    is copied, an unmarked one laid ``fill`` where the tile it replaces is
    marked (tiles walked as :func:`_move` walks nodes)."""
    k, ny, nx = a.shape
    nr, nc = marks.shape
    for q in range(k):
        for rr in range(nr):
            r = rr if dtj >= 0 else nr - 1 - rr
            rs = r + dtj
            for cc in range(nc):
                c = cc if dti >= 0 else nc - 1 - cc
                cs = c + dti
                if 0 <= rs < nr and 0 <= cs < nc and marks[rs, cs]:
                    for j in range(t):
                        for i in range(t):
                            a[q, r * t + j, c * t + i] = a[q, rs * t + j, cs * t + i]
                elif marks[r, c]:
                    for j in range(t):
                        for i in range(t):
                            a[q, r * t + j, c * t + i] = fill


@njit
def _tile_energies(c, kv_l, kphia_l, preload_l, nrm, cap, u, vel, S, H, E, px, py, hx, hy,
                   g, r0, c0, t, touched, out):
    """``out[a, b]``: the mechanical energy [J] of the tile at window row
    ``r0 + a t``, column ``c0 + b t`` on its own, where ``touched[a, b]``."""
    for a in range(out.shape[0]):
        for b in range(out.shape[1]):
            if not touched[a, b]:
                continue
            j0 = r0 + a * t; j1 = j0 + t; i0 = c0 + b * t; i1 = i0 + t
            out[a, b] = _carpet.mechanical_energy(
                c, kv_l, kphia_l, preload_l, nrm[:, j0:j1, i0:i1], cap[:, j0:j1, i0:i1],
                u[:, :, j0:j1, i0:i1], vel[:, :, j0:j1, i0:i1], S[:, j0:j1, i0:i1],
                H[:, j0:j1, i0:i1], E[:, j0:j1, i0:i1], px[:, j0:j1, i0:i1],
                py[:, j0:j1, i0:i1], hx[:, j0:j1, i0:i1], hy[:, j0:j1, i0:i1], True, g)


def strips(dj, di, shape, leaving):
    """The window's part that a shift by (``dj``, ``di``) nodes takes out
    (``leaving``: in the old window's rows and columns) or brings in (in the
    new one's), as blocks ((j0, j1), (i0, i1)): the rows across the whole
    width, then the columns of the other rows."""
    ny, nx = shape
    if abs(dj) >= ny or abs(di) >= nx:
        return [((0, ny), (0, nx))]
    if leaving:
        rj = (0, dj) if dj > 0 else (ny + dj, ny)
        ci = (0, di) if di > 0 else (nx + di, nx)
    else:
        rj = (ny - dj, ny) if dj > 0 else (0, -dj)
        ci = (nx - di, nx) if di > 0 else (0, -di)
    out = []
    if dj:
        out.append((rj, (0, nx)))
    if di:
        rest = (rj[1], ny) if rj[0] == 0 and dj else ((0, rj[0]) if dj else (0, ny))
        out.append((rest, ci))
    return out


@njit
def _hvar_all(S, n, s0, expo, out):
    """``out = H(S)`` node by node, with the kernel's own hardening function."""
    for k in range(S.shape[0]):
        out[k] = K._hvar(S[k], n, s0, expo)


class TileStore:
    """The soil outside a tiled carpet's window, and the window's place.

    ``carpet``: the window (a :class:`~mjsoil.soil.carpet.Carpet` laid with
    ``window=``); ``extent``, ``cell``, ``layers``: the grid's, as given to
    :func:`~mjsoil.soil.carpet.build_model`; ``grid`` (ny, nx) whole tiles
    of nodes; ``origin`` (j0, i0): the grid node of the window's first row
    and column (multiples of ``tile``).

    ``records``: {(tile row, tile column): record} of the stored tiles.
    """

    def __init__(self, carpet, *, extent, cell, layers, grid, origin, tile=TILE):
        self.carpet = carpet
        self.terrain = carpet.model.terrain
        self.extent = tuple(float(e) for e in extent)
        self.cell = float(cell)
        self.layers = int(layers)
        self.grid = tuple(int(a) for a in grid)
        self.tile = int(tile)
        self.origin = tuple(int(a) for a in origin)
        self.origin0 = self.origin
        self.shape = (carpet.model.ny, carpet.model.nx)
        if any(a % self.tile for a in self.grid + self.origin + self.shape):
            raise ValueError(f"grid {self.grid}, origin {self.origin} and window {self.shape} "
                             f"must be whole tiles of {self.tile} nodes")
        self.records = {}
        #: (name, (k, ny, nx) view, pristine value, stored) of every window array
        self.planes = []
        st = carpet.state
        for name in st.FIELDS:
            self.register(name, getattr(st, name), 0.0, True)
        for name, fill, kept in _CARPET_PLANES:
            arr = carpet.f_ext if name == "f_ext" else carpet.contact[name]
            self.register(name, arr, fill, kept)
        #: (rows, columns) the window moved by at its last shift [nodes]
        self.last_shift = (0, 0)
        self.shifts = 0
        self.last_energy = (0.0, 0.0)
        self._energy_in = 0.0
        #: thread CPU time [s] spent shifting (saving, moving, loading)
        self.shift_time = 0.0
        #: the same by part [s]: save (scan, deflate), move, lay (entering
        #: tiles from the terrain), load (records into the window)
        self.shift_parts = dict(save=0.0, move=0.0, lay=0.0, load=0.0)
        #: the window's tiles that may differ from pristine (uint8, tile rows x
        #: tile columns; marked by the owner's steps, see :meth:`use_marks`),
        #: or None: every tile scanned and moved at a shift
        self.marks = None
        #: verify at each save that every tile not marked is pristine (slow: tests)
        self.check_marks = False
        self._s_index = [k for k, p in enumerate(self.planes) if p[0] == "S"][0]
        self._h_index = [k for k, p in enumerate(self.planes) if p[0] == "H"][0]
        #: (surface [m], depth [m]) where the terrain is one level, equally
        #: deep, over the window (the same bits at every node of its model
        #: arrays); a shift whose entering nodes sample the same moves and
        #: lays none of the model's arrays; None: it does
        self._uniform = self._uniform_over((0, self.shape[0]), (0, self.shape[1]),
                                           self.origin, self._window_level())
        carpet.tiles = self

    # -- layout ------------------------------------------------------------
    def register(self, name, arr, fill, stored=True) -> None:
        """Move ``arr`` (..., ny, nx), a window array, with the window; a
        pristine node holds ``fill`` in it; ``stored``: kept in the records
        (else laid ``fill`` where tiles enter)."""
        ny, nx = self.shape
        if arr.shape[-2:] != (ny, nx):
            raise ValueError(f"{name}: shape {arr.shape} does not end in the window's {(ny, nx)}")
        view = arr.reshape((-1, ny, nx))
        if not np.shares_memory(view, arr):
            raise ValueError(f"{name}: not contiguous, cannot be moved in place")
        self.planes.append((name, view, fill, bool(stored)))

    def use_marks(self, marks) -> None:
        """The owner marks in ``marks`` (uint8, (ny / tile, nx / tile)) each
        window tile its steps write (the coupler does in its compiled step,
        from its footprints and domains): the tiles never marked hold
        pristine soil, and a shift skips them (no scan, no move). Whoever
        writes the window's arrays elsewhere (``f_ext`` by hand, say) marks
        those tiles too, or their soil is lost when they leave the window."""
        want = (self.shape[0] // self.tile, self.shape[1] // self.tile)
        if marks.shape != want or marks.dtype != np.uint8:
            raise ValueError(f"marks: shape {marks.shape}, dtype {marks.dtype}; the window "
                             f"needs {want}, uint8")
        # what the window holds now: a tile not pristine somewhere is marked
        t = self.tile
        cnt = np.zeros(want, np.int64)
        mask = np.zeros(self.shape, np.bool_)
        sel = np.ones(want, np.bool_)
        for p in self.planes:
            if p[0] not in _UNMOVED:
                _touched_block(p[1], 0, 0, t, p[2], mask, cnt, sel)
        marks[...] = cnt > 0
        self.marks = marks

    def tile_range(self, origin=None):
        """(tile rows, tile columns) of the window at ``origin`` (default its own)."""
        oj, oi = self.origin if origin is None else origin
        t = self.tile
        return (range(oj // t, (oj + self.shape[0]) // t),
                range(oi // t, (oi + self.shape[1]) // t))

    def node_xy(self, j, i):
        """World (x, y) [m] of grid node (row j, column i)."""
        return (self.extent[0] + self.cell * i, self.extent[2] + self.cell * j)

    # -- records -----------------------------------------------------------
    def _save_block(self, rows, cols, scan_all=False) -> float:
        """Record the tiles of window rows ``rows``, columns ``cols`` (whole
        tiles), dropping the records of those pristine again; returns the
        mechanical energy [J] of the tiles recorded (each on its own). Only
        the tiles the steps marked are read (:meth:`use_marks`; ``scan_all``
        or no marks: every tile), the others are pristine."""
        t = self.tile
        (r0, r1), (c0, c1) = rows, cols
        nr, nc = (r1 - r0) // t, (c1 - c0) // t
        if nr <= 0 or nc <= 0:
            return 0.0
        if self.marks is None or scan_all:
            sel = np.ones((nr, nc), np.bool_)
        else:
            sel = self.marks[r0 // t:r0 // t + nr, c0 // t:c0 // t + nc] != 0
            if self.check_marks:
                full = np.ones((nr, nc), np.bool_)
                chk = np.zeros((r1 - r0, c1 - c0), np.bool_)
                cn = np.zeros((nr, nc), np.int64)
                for p in self.planes:
                    if p[0] not in _UNMOVED:
                        _touched_block(p[1], r0, c0, t, p[2], chk, cn, full)
                bad = (cn > 0) & ~sel
                if bad.any():
                    a, b = np.argwhere(bad)[0]
                    raise RuntimeError(f"tile ({a}, {b}) of block {rows} x {cols} holds soil "
                                       f"that differs from pristine but was never marked")
            if not sel.any():
                for a in range(nr):
                    for b in range(nc):
                        self.records.pop(((self.origin[0] + r0) // t + a,
                                          (self.origin[1] + c0) // t + b), None)
                return 0.0
        mask = np.zeros((r1 - r0, c1 - c0), np.bool_)
        cnt = np.zeros((nr, nc), np.int64)
        present = []                # (plane index, per-tile counts of non-pristine values)
        for k, p in enumerate(self.planes):
            if p[3]:
                cnt[...] = 0
                _touched_block(p[1], r0, c0, t, p[2], mask, cnt, sel)
                if cnt.any():
                    present.append((k, cnt.copy()))
        touched = mask.reshape(nr, t, nc, t).any(axis=(1, 3))
        en = np.zeros((nr, nc))
        if touched.any():
            m, st = self.carpet.model, self.carpet.state
            _tile_energies(m.const, m.kv_l, m.kphia_l, m.preload_l, m.normal, m.capacity, st.u,
                           st.vel, st.S, st.H, st.E, st.px, st.py, st.hx, st.hy, m.gravity,
                           r0, c0, t, touched, en)
        for a in range(nr):
            for b in range(nc):
                key = ((self.origin[0] + r0) // t + a, (self.origin[1] + c0) // t + b)
                self.records.pop(key, None)
                if touched[a, b]:
                    self._record(key, r0 + a * t, c0 + b * t,
                                 mask[a * t:(a + 1) * t, b * t:(b + 1) * t],
                                 [k for k, c in present if c[a, b] > 0], float(en[a, b]))
        return float(en.sum())

    def _save(self, tj, ti) -> float:
        """Record tile (tj, ti) of the window (see :meth:`_save_block`)."""
        t = self.tile
        r0 = tj * t - self.origin[0]
        c0 = ti * t - self.origin[1]
        return self._save_block((r0, r0 + t), (c0, c0 + t))

    def _record(self, key, r0, c0, touched, kept, energy) -> None:
        """The record of the tile at window row ``r0``, column ``c0``: its
        ``touched`` nodes (t, t), the values there of the planes ``kept``
        (those not pristine at all of them), its mechanical ``energy`` [J]."""
        t = self.tile
        sl = (slice(None), slice(r0, r0 + t), slice(c0, c0 + t))
        n = int(touched.sum())
        present = 0
        chunks = []
        vals = {k: self.planes[k][1][sl][:, touched] for k in kept}
        hs, sk = self._h_index, self._s_index
        if hs in vals and sk in vals:
            c = self.carpet.model.const
            h2 = np.empty(vals[sk].size)
            _hvar_all(vals[sk].astype(np.float64).ravel(), c[K.C_N], c[K.C_S0],
                      c[K.C_EXPO] > 0.5, h2)
            if np.array_equal(h2.astype(vals[hs].dtype).view(np.uint8),
                              np.ascontiguousarray(vals[hs]).ravel().view(np.uint8)):
                del vals[hs]            # derivable from S, bit for bit
                present |= 1 << 62
        low = []
        for k, v_ in vals.items():
            present |= 1 << k
            a = np.ascontiguousarray(v_)
            isz = a.dtype.itemsize
            # byte-shuffled: the high bytes of neighbouring values agree and
            # deflate; the RAW_BYTES lowest (mantissa noise) may be kept raw
            b = a.view(np.uint8).reshape(a.shape[0], n, isz).transpose(0, 2, 1)
            low.append(b[:, :RAW_BYTES].tobytes())
            chunks.append(b[:, RAW_BYTES:].tobytes())
        self.records[key] = (np.packbits(touched).tobytes(), present, b"".join(low),
                             zlib.compress(b"".join(chunks), ZLIB_LEVEL), energy)

    def _values(self, rec):
        """The touched mask (t, t) of a record, and its planes' values at
        the touched nodes: [(plane index, (k, n) array)]."""
        mask, present, low, high, _ = rec
        t = self.tile
        touched = np.unpackbits(np.frombuffer(mask, np.uint8))[:t * t].reshape(t, t).astype(bool)
        n = int(touched.sum())
        high = zlib.decompress(high)
        out = []
        pl = ph = 0
        for k, (name, view, fill, stored) in enumerate(self.planes):
            if not (present >> k) & 1:
                continue
            kk, isz = view.shape[0], view.dtype.itemsize
            h = RAW_BYTES
            lo_ = np.frombuffer(low, np.uint8, kk * h * n, pl).reshape(kk, h, n)
            hi_ = np.frombuffer(high, np.uint8, kk * (isz - h) * n, ph).reshape(kk, isz - h, n)
            pl += kk * h * n
            ph += kk * (isz - h) * n
            b = np.concatenate([lo_, hi_], axis=1).transpose(0, 2, 1).copy()
            out.append((k, b.view(view.dtype).reshape(kk, n)))
        return touched, out

    def _load(self, tj, ti) -> None:
        """Tile (tj, ti) of the window from its record (its arrays already
        laid pristine); the record leaves the store (the window holds it)."""
        rec = self.records.pop((tj, ti), None)
        if rec is None:
            return
        t = self.tile
        present = rec[1]
        touched, vals = self._values(rec)
        n = int(touched.sum())
        self._energy_in += rec[4]
        r0 = tj * t - self.origin[0]
        c0 = ti * t - self.origin[1]
        if self.marks is not None:
            self.marks[r0 // t, c0 // t] = 1
        for k, a in vals:
            self.planes[k][1][:, r0:r0 + t, c0:c0 + t][:, touched] = a
        if (present >> 62) & 1:
            c = self.carpet.model.const
            S = self.planes[self._s_index][1][:, r0:r0 + t, c0:c0 + t]
            H = self.planes[self._h_index][1][:, r0:r0 + t, c0:c0 + t]
            s = np.ascontiguousarray(S[:, touched]).astype(np.float64).ravel()
            h2 = np.empty(s.size)
            _hvar_all(s, c[K.C_N], c[K.C_S0], c[K.C_EXPO] > 0.5, h2)
            H[:, touched] = h2.reshape(S.shape[0], n).astype(H.dtype)

    def store_bytes(self) -> int:
        """Real bytes the store takes: each record's buffers and Python
        objects (``sys.getsizeof``: the bytes objects, the tuple, the key and
        its ints, the dict's slot)."""
        total = sys.getsizeof(self.records)
        for key, rec in self.records.items():
            total += sys.getsizeof(key) + sum(sys.getsizeof(a) for a in key)
            total += sys.getsizeof(rec) + sum(sys.getsizeof(a) for a in rec)
        return total

    def touched_nodes(self) -> int:
        """Touched nodes (state differs from pristine) of the stored tiles."""
        t = self.tile
        return sum(int(np.unpackbits(np.frombuffer(r[0], np.uint8))[:t * t].sum())
                   for r in self.records.values())

    def save_all(self) -> None:
        """Record every tile of the window too (the window keeps its state):
        for measuring what the whole soil would take in the store."""
        self._save_block((0, self.shape[0]), (0, self.shape[1]), scan_all=True)

    # -- the window's motion ----------------------------------------------
    def _window_level(self):
        """(surface, depth) [m] of the window's first node, if every model
        array of the window holds one value per leading index (else None)."""
        m = self.carpet.model
        for name in _MODEL_PLANES:
            a = getattr(m, name).reshape((-1,) + self.shape)
            if not all(np.all(a[k] == a[k].flat[0]) for k in range(a.shape[0])):
                return None
        x, y = self.node_xy(np.array([self.origin[0]]), np.array([self.origin[1]]))
        surf, depth = self.terrain.sample(x, y)
        return float(np.asarray(surf, float).ravel()[0]), float(np.asarray(depth, float).ravel()[0])

    def _uniform_over(self, rows, cols, origin, level):
        """``level`` if the terrain samples it (surface, depth) [m] at every
        node of window rows ``rows``, columns ``cols`` at ``origin``, and at
        those one node around them (where :func:`~mjsoil.soil.carpet.lay_nodes`
        reads it for the normals): the laid arrays there are the window's
        own values, bit for bit. Else None."""
        if level is None:
            return None
        (j0, j1), (i0, i1) = rows, cols
        if j1 <= j0 or i1 <= i0:
            return level
        gj = np.arange(max(origin[0] + j0 - 1, 0), min(origin[0] + j1 + 1, self.grid[0]))
        gi = np.arange(max(origin[1] + i0 - 1, 0), min(origin[1] + i1 + 1, self.grid[1]))
        x, y = self.node_xy(gj[:, None], gi[None, :])
        x, y = np.broadcast_arrays(x, y)
        surf, depth = self.terrain.sample(x, y)
        if np.all(np.asarray(surf, float) == level[0]) and np.all(np.asarray(depth, float)
                                                                 == level[1]):
            return level
        return None

    def _lay(self, rows, cols, origin) -> bool:
        """Lay the model's arrays of window rows ``rows``, columns ``cols``
        (window indices) from the terrain; returns whether they are flat."""
        (j0, j1), (i0, i1) = rows, cols
        if j1 <= j0 or i1 <= i0:
            return True
        m = self.carpet.model
        e = self.extent
        lay = _carpet.lay_nodes(self.terrain, e[0], e[2], self.cell, m.dims, self.layers,
                                self.grid, (origin[0] + j0, origin[0] + j1),
                                (origin[1] + i0, origin[1] + i1))
        for name in _MODEL_PLANES:
            getattr(m, name)[..., j0:j1, i0:i1] = lay[name]
        return lay["flat"]

    def _set_model(self, origin, rows, cols, lay=True) -> None:
        """The model's node coordinates at ``origin``, and its arrays of the
        window blocks ``rows``, ``cols`` laid from the terrain (``lay``)."""
        m = self.carpet.model
        arrs = [getattr(m, n) for n in _MODEL_PLANES] + [m.x, m.y, m.const]
        for a in arrs:
            a.setflags(write=True)
        try:
            ny, nx = self.shape
            e = self.extent
            m.x[:] = e[0] + self.cell * np.arange(origin[1], origin[1] + nx)
            m.y[:] = e[2] + self.cell * np.arange(origin[0], origin[0] + ny)
            flat = True
            for r, c in zip(rows if lay else (), cols):
                flat &= self._lay(r, c, origin)
            if not flat:
                # a window with slopes: the kernel reads the normals from now on
                m.const[K.C_FLAT] = 0.0
        finally:
            for a in arrs:
                a.setflags(write=False)

    def shift(self, dtj: int, dti: int, live=None) -> None:
        """Move the window by ``dtj`` tile rows and ``dti`` tile columns
        (within the grid): leaving tiles saved, the rest moved, entering
        tiles laid from the terrain and loaded from their records.

        With the owner's marks (:meth:`use_marks`) only the marked tiles
        are scanned, saved and moved, every array alike (``live`` unused).
        Without: ``live`` (j0, j1, i0, i1): the window box outside which the
        stale contact arrays (not stored) are not read before they are
        written (the footprints: a mass out of them has no contact): only
        it moves of those (None: they move whole). :attr:`last_energy` (out, in):
        the mechanical energy [J] of the tiles that left and entered (each
        tile on its own)."""
        t0 = time.thread_time()
        dtj, dti = int(dtj), int(dti)
        t = self.tile
        ny, nx = self.shape
        dj, di = int(dtj) * t, int(dti) * t
        old = self.origin
        new = (old[0] + dj, old[1] + di)
        if not (0 <= new[0] <= self.grid[0] - ny and 0 <= new[1] <= self.grid[1] - nx):
            raise ValueError(f"window shift by ({dtj}, {dti}) tiles leaves the grid: origin "
                             f"{new} outside [0, {self.grid[0] - ny}] x [0, {self.grid[1] - nx}]")
        orow, ocol = self.tile_range(old)
        nrow, ncol = self.tile_range(new)
        # one level, equally deep, where the nodes enter too: the model's
        # arrays hold their values (nothing to move, nothing to lay)
        uniform = self._uniform is not None and all(
            self._uniform_over(r, c, new, self._uniform) is not None
            for r, c in strips(dj, di, self.shape, False))
        if not uniform:
            self._uniform = None
        e_out = sum(self._save_block(r, c) for r, c in strips(dj, di, self.shape, True))
        t1 = time.thread_time()
        self._energy_in = 0.0
        m = self.carpet.model
        # what stays in the window moves: new[j] = old[j + dj]
        dst_j = slice(max(-dj, 0), ny + min(-dj, 0))
        dst_i = slice(max(-di, 0), nx + min(-di, 0))
        keep = abs(dj) < ny and abs(di) < nx
        for a in (getattr(m, n) for n in _MODEL_PLANES):
            a.setflags(write=True)
        try:
            mk = self.marks
            if mk is not None:
                # the marked tiles only (the others pristine): the stale
                # contact arrays too (they stay pristine where not marked)
                for p in self.planes:
                    if p[0] not in _UNMOVED:
                        _move_tiles(p[1], dtj, dti, t, p[1].dtype.type(p[2]), mk)
                old_mk = mk.copy()
                mk[...] = 0
                nr, nc = mk.shape
                rs = slice(max(-dtj, 0), nr + min(-dtj, 0))
                cs = slice(max(-dti, 0), nc + min(-dti, 0))
                if keep:
                    mk[rs, cs] = old_mk[max(dtj, 0):nr + min(dtj, 0),
                                        max(dti, 0):nc + min(dti, 0)]
                live = None
                stale = []
                moving = []
            else:
                stale = [p for p in self.planes if not p[3] and p[0] not in _UNMOVED]
                moving = [(p[1], p[2], True) for p in self.planes if p[3] or
                          (live is None and p[0] not in _UNMOVED)]
            # (the model's entering nodes are laid from the terrain below)
            if not uniform:
                moving += [(getattr(m, n).reshape((-1, ny, nx)), 0.0, False)
                           for n in _MODEL_PLANES]
            for view, fill, refill in moving:
                _move(view, dj, di, view.dtype.type(fill), refill)
            if live is not None and live[1] > live[0] and live[3] > live[2]:
                j0, j1, i0, i1 = live
                if not (0 <= j0 - dj and j1 - dj <= ny and 0 <= i0 - di and i1 - di <= nx):
                    raise ValueError(f"shift: the live box {live} leaves the window")
                for p in stale:
                    blk = p[1][:, j0:j1, i0:i1].copy()
                    p[1][:, j0 - dj:j1 - dj, i0 - di:i1 - di] = blk
        finally:
            for a in (getattr(m, n) for n in _MODEL_PLANES):
                a.setflags(write=False)
        self.origin = new
        t2 = time.thread_time()
        # the entering nodes: the rows that came in (all columns), then the
        # columns that came in (the other rows)
        if keep:
            er = (dst_j.stop, ny) if dj > 0 else (0, dst_j.start)
            ec = (dst_i.stop, nx) if di > 0 else (0, dst_i.start)
            rest = (dst_j.start, dst_j.stop)
            self._set_model(new, [er, rest], [(0, nx), ec], lay=not uniform)
        else:
            self._set_model(new, [(0, ny)], [(0, nx)], lay=not uniform)
        t3 = time.thread_time()
        for tj in nrow:
            for ti in ncol:
                if tj not in orow or ti not in ocol:
                    self._load(tj, ti)
        t4 = time.thread_time()
        for k, a, b in (("save", t0, t1), ("move", t1, t2), ("lay", t2, t3), ("load", t3, t4)):
            self.shift_parts[k] += b - a
        self.last_shift = (dj, di)
        self.last_energy = (e_out, self._energy_in)
        self.shifts += 1
        self.shift_time += time.thread_time() - t0

    def reset(self) -> None:
        """Pristine soil everywhere (the store emptied), the window back at its
        first place (the carpet's own arrays already reset by the carpet)."""
        self.records.clear()
        ny, nx = self.shape
        for _, view, fill, _ in self.planes:
            view[...] = fill
        if self.marks is not None:
            self.marks[...] = 0
        self.last_shift = (self.origin0[0] - self.origin[0], self.origin0[1] - self.origin[1])
        self.origin = self.origin0
        self._set_model(self.origin, [(0, ny)], [(0, nx)])
        self._uniform = self._uniform_over((0, ny), (0, nx), self.origin, self._window_level())

    # -- queries -----------------------------------------------------------
    def height(self, x, y) -> np.ndarray:
        """Surface height [m] at points (x, y) [m] anywhere on the grid,
        bilinear between masses: the window's masses, a stored tile's, or
        the terrain's rest surface where the soil was never touched (the
        grid's edge clamps, as the dense carpet's does)."""
        x = np.asarray(x, float); y = np.asarray(y, float)
        x, y = np.broadcast_arrays(x, y)
        gny, gnx = self.grid
        e, c = self.extent, self.cell
        fx = np.clip((x - e[0]) / c, 0.0, gnx - 1.000001)
        fy = np.clip((y - e[2]) / c, 0.0, gny - 1.000001)
        i0 = fx.astype(np.int64); tx = fx - i0
        j0 = fy.astype(np.int64); ty = fy - j0
        z = [self._node_heights(j0 + a, i0 + b) for a in (0, 1) for b in (0, 1)]
        return ((z[0] * (1 - tx) + z[1] * tx) * (1 - ty) + (z[2] * (1 - tx) + z[3] * tx) * ty)

    def _node_heights(self, j, i) -> np.ndarray:
        """Surface height [m] of grid nodes (j, i) (arrays of one shape)."""
        out = np.empty(j.shape)
        ny, nx = self.shape
        oj, oi = self.origin
        wj, wi = j - oj, i - oi
        inw = (wj >= 0) & (wj < ny) & (wi >= 0) & (wi < nx)
        m, st = self.carpet.model, self.carpet.state
        out[inw] = m.rest_z[-1][wj[inw], wi[inw]] + st.u[2, -1][wj[inw], wi[inw]]
        rest = ~inw
        if rest.any():
            jj, ii = j[rest], i[rest]
            x, y = self.node_xy(jj, ii)
            surf, depth = self.terrain.sample(x, y)
            depth = np.asarray(depth, float)
            # the top layer's rest height, as lay_nodes makes it
            z = (np.asarray(surf, float) - depth) + depth * 1.0
            t = self.tile
            keys = (jj // t) * (1 << 32) + (ii // t)
            for key in np.unique(keys):
                tj, ti = int(key >> 32), int(key & 0xFFFFFFFF)
                if (tj, ti) not in self.records:
                    continue
                sel = keys == key
                z[sel] += self._tile_uz(tj, ti)[jj[sel] - tj * t, ii[sel] - ti * t]
            out[rest] = z
        return out

    def tile_state(self, tj, ti) -> dict:
        """Every stored array of tile (tj, ti) of the grid as the soil holds
        it: {name: (k, tile, tile)} (pristine for a tile never touched; the
        window's own values for a tile in it)."""
        t = self.tile
        rows, cols = self.tile_range()
        if tj in rows and ti in cols:
            r0 = tj * t - self.origin[0]
            c0 = ti * t - self.origin[1]
            return {p[0]: p[1][:, r0:r0 + t, c0:c0 + t].copy() for p in self.planes if p[3]}
        out = {p[0]: np.full((p[1].shape[0], t, t), p[2], p[1].dtype)
               for p in self.planes if p[3]}
        rec = self.records.get((tj, ti))
        if rec is None:
            return out
        present = rec[1]
        touched, vals = self._values(rec)
        n = int(touched.sum())
        for k, a in vals:
            out[self.planes[k][0]][:, touched] = a
        if (present >> 62) & 1:
            c = self.carpet.model.const
            s_ = out["S"][:, touched].astype(np.float64).ravel()
            h2 = np.empty(s_.size)
            _hvar_all(s_, c[K.C_N], c[K.C_S0], c[K.C_EXPO] > 0.5, h2)
            out["H"][:, touched] = h2.reshape(-1, n).astype(out["H"].dtype)
        return out

    def _tile_uz(self, tj, ti) -> np.ndarray:
        """(tile, tile) surface displacement uz [m] of a stored tile."""
        u = self.tile_state(tj, ti)["u"]
        return u[3 * self.layers - 1].astype(np.float64)


def window_for(grid, focus_nodes, reach_nodes, tile=TILE):
    """(origin (j0, i0), shape (ny, nx)) in nodes of a window of whole tiles
    over ``focus_nodes`` (j0, j1, i0, i1) grown by ``reach_nodes`` on every
    side and by one tile more (the least a shift moves), centred on it and
    kept within ``grid`` (ny, nx) (whole tiles)."""
    out_o, out_s = [], []
    for (a, b), n in zip(((focus_nodes[0], focus_nodes[1]), (focus_nodes[2], focus_nodes[3])),
                         grid):
        need = (b - a) + 2 * reach_nodes + tile
        w = min(int(math.ceil(need / tile)) * tile, n)
        mid = 0.5 * (a + b)
        o = int(round((mid - w / 2) / tile)) * tile
        o = min(max(o, 0), n - w)
        out_o.append(o); out_s.append(w)
    return tuple(out_o), tuple(out_s)


def tiled_grid(extent, cell, tile=TILE):
    """(ny, nx) nodes of the tiled grid over ``extent`` [m]: the dense grid's
    (:func:`~mjsoil.soil.carpet.check_grid_size`'s), rounded up to whole tiles
    (the grid covers the extent, its last node up to a tile past it)."""
    nx = _carpet._axis_count(extent[0], extent[1], cell)
    ny = _carpet._axis_count(extent[2], extent[3], cell)
    return (int(math.ceil(ny / tile)) * tile, int(math.ceil(nx / tile)) * tile)


def tiled_carpet(params, terrain=None, *, extent, cell, focus, reach, layers=1, gravity=9.81,
                 dtype=np.float64, tile=TILE, extra_per_cell=0, what="soil window"):
    """A tiled soil over ``extent`` (xmin, xmax, ymin, ymax) [m] at ``cell``
    [m] (3D only): its :class:`~mjsoil.soil.carpet.Carpet` window covers
    ``focus`` (xmin, xmax, ymin, ymax) [m] (the bodies) plus ``reach`` [m]
    on every side, in whole tiles of ``tile`` nodes; the carpet's ``tiles``
    is its :class:`TileStore`. The memory check is the window's."""
    cell = float(cell)
    tile = int(tile)
    if tile < 4:
        raise ValueError(f"tile = {tile!r} is invalid: valid range is [4, inf) nodes")
    ext = tuple(float(e) for e in extent)
    if len(ext) != 4:
        raise ValueError(f"a tiled soil needs extent (xmin, xmax, ymin, ymax), got {extent!r}")
    grid = tiled_grid(ext, cell, tile)
    f = [(focus[0] - ext[0]) / cell, (focus[1] - ext[0]) / cell,
         (focus[2] - ext[2]) / cell, (focus[3] - ext[2]) / cell]
    fn = (int(math.floor(f[2])), int(math.ceil(f[3])) + 1, int(math.floor(f[0])),
          int(math.ceil(f[1])) + 1)
    origin, shape = window_for(grid, fn, int(math.ceil(reach / cell)), tile)
    car = _carpet.Carpet(params, terrain, extent=ext, cell=cell, dims=3, layers=layers,
                         gravity=gravity, dtype=dtype, extra_per_cell=extra_per_cell, what=what,
                         grid=grid, window=(origin[0], origin[0] + shape[0], origin[1],
                                            origin[1] + shape[1]))
    TileStore(car, extent=ext, cell=cell, layers=layers, grid=grid, origin=origin, tile=tile)
    return car
