"""The plastic carpet (paper §5.2): one layer of point masses over a rigid
substratum, in 2D (a chain in the x–z plane) or 3D (a grid).

:class:`CarpetModel` is static (topology, masses, limits, derived per-node
constants); :class:`CarpetState` holds what changes (positions, velocities,
plastic state); :class:`Carpet` owns both, validates input and calls the
kernel in :mod:`mjsoil.soil._carpet_kernel`.

Per-node values follow from per-area parameters (:class:`SoilParams`) and the
cell size, so that results converge as the grid is refined.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from .._numba import njit
from . import _carpet_kernel as K
from .params import SoilParams
from . import terrain as _terrain

#: speed [m/s] above which a soil mass is declared diverged
V_DIVERGED = 200.0
#: fraction of the stability bound used when the carpet picks its own substeps
SAFETY = 0.9
#: fraction of the machine's physical memory a soil grid may take; the rest is
#: for building it (meshgrid, terrain samples and gradients: about a dozen
#: float64 temporaries per cell), MuJoCo, Python and the compiled code
MEMORY_FRACTION = 0.5


#: step rows ``j0:j1``, columns ``i0:i1`` of a carpet by ``h`` [s]:
#: ``carpet_region(h, cs, j0, j1, i0, i1, diag)`` with ``cs`` from
#: :meth:`Carpet.kernel_args` (see :mod:`mjsoil.soil._carpet_kernel`); callable
#: from other numba functions
carpet_region = K.carpet_region


class SoilDivergenceError(RuntimeError):
    """The soil integration went unstable; the message says where and why."""


@dataclass(frozen=True, eq=False)
class CarpetModel:
    """Static part of a carpet. Arrays are read-only.

    Grid: ``nx`` columns along x at ``x[i]`` [m], ``ny`` rows along y at
    ``y[j]`` [m] (``ny == 1`` for the 2D chain, whose strip has width ``dy``);
    ``nl`` stratified layers (1 = the paper's single layer, Fig. 6b).
    """

    params: SoilParams
    dims: int
    x: np.ndarray              # (nx,) node x [m]
    y: np.ndarray              # (ny,) node y [m]
    dx: float                  # [m]
    dy: float                  # [m] (2D: strip width)
    rest_z: np.ndarray         # (nl, ny, nx) rest height of each node [m]
    substratum: np.ndarray     # (ny, nx) rigid substratum height [m]
    normal: np.ndarray         # (3, ny, nx) rest surface normal
    capacity: np.ndarray       # (nl, ny, nx) compaction capacity of each parent link [m]
    floor: np.ndarray          # (nl, ny, nx) lowest uz [m] (node at the substratum)
    const: np.ndarray          # packed kernel constants, see _carpet_kernel.C_*
    kv_l: np.ndarray           # (nl,) compression stiffness per node [N/m]
    kphia_l: np.ndarray        # (nl,) hardening coefficient per node [N/m^n or N]
    preload_l: np.ndarray      # (nl,) weight carried by each parent link [N]
    gravity: float             # [m/s²]
    terrain: object = None

    @property
    def nx(self) -> int: return self.x.shape[0]
    @property
    def ny(self) -> int: return self.y.shape[0]
    @property
    def nl(self) -> int: return self.rest_z.shape[0]
    @property
    def n_masses(self) -> int: return self.nl * self.nx * self.ny
    @property
    def cell_area(self) -> float: return self.dx * self.dy
    @property
    def node_mass(self) -> float: return float(self.const[K.C_MASS])
    @property
    def extent(self) -> tuple:
        """(xmin, xmax, ymin, ymax) of the nodes [m]; 2D: y is the strip's edges."""
        if self.dims == 2:
            return (self.x[0], self.x[-1], self.y[0] - self.dy / 2, self.y[0] + self.dy / 2)
        return (self.x[0], self.x[-1], self.y[0], self.y[-1])

    def omega_max(self, extra_stiffness_per_area: float = 0.0) -> float:
        """Highest angular frequency of the linearised carpet [rad/s] (the
        grid Laplacian's eigenvalues lie in [0, 4) per axis); an extra
        stiffness per area [Pa/m] (e.g. a contact) adds to the anchors'."""
        c = self.const
        a = self.cell_area
        kvf = 1.0 if self.nl == 1 else 4.0        # a chain of layers doubles twice
        w2v = (kvf * self.kv_l.max() + 4 * c[K.C_GX] + 4 * c[K.C_GY]
               + extra_stiffness_per_area * a) / c[K.C_MASS]
        w2h = (kvf * c[K.C_KH] + 4 * c[K.C_KPX] + 4 * c[K.C_KPY]) / c[K.C_MASS]
        return math.sqrt(max(w2v, w2h))

    def stable_dt(self, extra_stiffness_per_area: float = 0.0) -> float:
        """Largest stable step [s] of the symplectic-Euler scheme: ``ω² h² +
        2 γ h < 4`` with ``γ`` the explicit (neighbour-link) damping rate;
        the anchor viscosities are implicit and do not limit it."""
        w = self.omega_max(extra_stiffness_per_area)
        c = self.const
        gam = (4 * c[K.C_DX] + 4 * c[K.C_DY]) / c[K.C_MASS]
        return (-gam + math.sqrt(gam * gam + 4 * w * w)) / (w * w)



@njit
def _elastic(k, cap, d):
    """Energy [J] of an elasto-plastic link of stiffness ``k`` [N/m], yield
    force ``cap`` [N], at extension ``d`` [m]: ``f² / 2k``, ``f`` capped at
    the yield (a stretch past it is plastic flow, not stored)."""
    if k <= 0.0:
        return 0.0
    f = min(abs(k * d), cap)
    return 0.5 * f * f / k


@njit(forceinline=True)
def _node_energy(c, kv, kphia, preload, nrm, cap, u, vel, S, H, E, px, py, hx, hy, dims3, mg,
                 l, j, i, ke, el, pot):
    """(ke, el, pot) plus node (layer ``l``, row ``j``, column ``i``)'s terms
    of :func:`mechanical_energy`: its kinetic and potential energy, its
    parent link's and the links to its neighbours at ``i + 1`` and ``j + 1``
    (``kv``, ``kphia``, ``preload``: the layer's)."""
    nl, ny, nx = S.shape
    m = c[K.C_MASS]
    kh = c[K.C_KH]
    n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
    vx = vel[0, l, j, i]; vy = vel[1, l, j, i]; vz = vel[2, l, j, i]
    ke += 0.5 * m * (vx * vx + vy * vy + vz * vz)
    rx = u[0, l, j, i]; ry = u[1, l, j, i]; rz = u[2, l, j, i]
    # potential of the net constant force m g (n2 n - e_z)
    pot -= mg * ((n2 * n0) * rx + (n2 * n1) * ry + (n2 * n2 - 1.0) * rz)
    if l > 0:
        rx -= u[0, l - 1, j, i]; ry -= u[1, l - 1, j, i]; rz -= u[2, l - 1, j, i]
    w = -(rx * n0 + ry * n1 + rz * n2)
    e = E[l, j, i]
    fe = kv * (w - S[l, j, i] - e)
    qc = kphia * H[l, j, i]
    if fe > qc:
        # compaction; past the capacity the substratum carries the rest
        fe = kv * (w - cap[l, j, i]) if w - e - qc / kv >= cap[l, j, i] - e else qc
    fe = max(fe, -c[K.C_TENSA])
    el += 0.5 * fe * fe / kv
    fn = preload * n2 + fe
    tx = rx + w * n0; ty = ry + w * n1; tz = rz + w * n2
    capt = c[K.C_COHA] + max(fn, 0.0) * c[K.C_TANPHI]
    el += _elastic(kh, capt, math.sqrt(tx * tx + ty * ty + tz * tz))
    if i + 1 < nx:
        hh = max(H[l, j, i], H[l, j, i + 1])
        el += _elastic(c[K.C_GX], c[K.C_CAPX] * hh,
                       u[2, l, j, i + 1] - u[2, l, j, i] - px[l, j, i])
        el += _elastic(c[K.C_KPX], c[K.C_HCAPX],
                       u[0, l, j, i + 1] - u[0, l, j, i] - hx[l, j, i])
    if dims3 and j + 1 < ny:
        hh = max(H[l, j, i], H[l, j + 1, i])
        el += _elastic(c[K.C_GY], c[K.C_CAPY] * hh,
                       u[2, l, j + 1, i] - u[2, l, j, i] - py[l, j, i])
        el += _elastic(c[K.C_KPY], c[K.C_HCAPY],
                       u[1, l, j + 1, i] - u[1, l, j, i] - hy[l, j, i])
    return ke, el, pot


@njit
def mechanical_energy(c, kv_l, kphia_l, preload_l, nrm, cap, u, vel, S, H, E, px, py, hx, hy,
                      dims3, g):
    """Kinetic + elastic + potential energy [J] of a carpet's state (arrays
    as in :func:`carpet_region`), from its rest state (0 there).

    Elastic: each link's ``f² / 2k`` with its force as the next step's return
    mapping leaves it (capped at its yield): the parent links' compression
    (hardening, tension cut-off, the substratum past the capacity) and
    Mohr–Coulomb shear, the neighbour links' edge shear and in-plane
    cohesion. Potential: of the constant forces on each node, its weight and
    the preloads of its parent links, net ``m g (n_z n - e_z)`` (zero on
    flat ground, the downhill pull on a slope)."""
    nl, ny, nx = S.shape
    mg = c[K.C_MASS] * g
    ke = 0.0
    el = 0.0
    pot = 0.0
    for l in range(nl):
        for j in range(ny):
            for i in range(nx):
                ke, el, pot = _node_energy(c, kv_l[l], kphia_l[l], preload_l[l], nrm, cap, u,
                                           vel, S, H, E, px, py, hx, hy, dims3, mg, l, j, i,
                                           ke, el, pot)
    return ke + el + pot


#: the marks of :func:`mechanical_energy_tiles`: a tile never written (its
#: state zero), written since the last sum (its energy to sum again), written
#: before it (its energy kept)
UNMARKED, MARK_NEW, MARK_SUMMED = 0, 1, 2


@njit
def mechanical_energy_tiles(c, kv_l, kphia_l, preload_l, nrm, cap, u, vel, S, H, E, px, py,
                            hx, hy, dims3, g, marks, t, cache, fresh):
    """:func:`mechanical_energy` tile by tile (``t`` x ``t`` nodes; the
    grid's last tiles possibly cut), the tiles' own sums kept in ``cache``
    (tile rows, tile columns) [J]: a tile's terms are its nodes' (their
    links at ``i + 1``, ``j + 1`` included), summed again where the tile or
    the tile right of it or below it is marked ``MARK_NEW`` in ``marks``
    (uint8, tile rows x tile columns; every tile if ``fresh``), and kept
    from the last sum elsewhere; ``MARK_NEW`` marks become ``MARK_SUMMED``
    (not if ``fresh``). A tile ``UNMARKED`` holds the zero state (the marks'
    contract), whose terms are exactly 0 unless a neighbour right or below
    is marked: the same energy as the whole grid's, summed in another order
    (round-off), for a pass over the tiles written since the last sum."""
    nl, ny, nx = S.shape
    nr, nc = marks.shape
    mg = c[K.C_MASS] * g
    for a in range(nr):
        for b in range(nc):
            m0 = marks[a, b]
            mr = marks[a, b + 1] if b + 1 < nc else 0
            md = marks[a + 1, b] if a + 1 < nr else 0
            if fresh:
                stale = m0 != UNMARKED or mr != UNMARKED or md != UNMARKED
                if not stale:
                    cache[a, b] = 0.0
            else:
                stale = m0 == MARK_NEW or mr == MARK_NEW or md == MARK_NEW
            if not stale:
                continue
            ke = 0.0
            el = 0.0
            pot = 0.0
            for l in range(nl):
                for j in range(a * t, min(a * t + t, ny)):
                    for i in range(b * t, min(b * t + t, nx)):
                        ke, el, pot = _node_energy(c, kv_l[l], kphia_l[l], preload_l[l], nrm,
                                                   cap, u, vel, S, H, E, px, py, hx, hy, dims3,
                                                   mg, l, j, i, ke, el, pot)
            cache[a, b] = ke + el + pot
    total = 0.0
    for a in range(nr):
        for b in range(nc):
            total += cache[a, b]
            if not fresh and marks[a, b] == MARK_NEW:
                marks[a, b] = MARK_SUMMED
    return total


@njit
def _count_nonzero_tiles(a, t, marks, cnt):
    """``cnt[a, b] +=`` the values of ``a`` (k, ny, nx) that are not 0 in
    each tile (``t`` x ``t`` nodes) where ``marks`` is ``UNMARKED``. Row by
    row: a whole row is counted first, in one vectorised loop, and its
    tiles one by one only where it holds a value that is not 0 (on a grid
    mostly at rest, a few rows): a car's 201 x 839 nodes, 14 planes at rest,
    0.7 ms instead of 6.6 tile by tile (32-value loops, each with its
    set-up, jumping a row's length every 32 values)."""
    k, ny, nx = a.shape
    nr, nc = marks.shape
    for q in range(k):
        for j in range(ny):
            n = 0
            for i in range(nx):
                n += a[q, j, i] != 0.0
            if n == 0:
                continue
            r = j // t
            for b in range(nc):
                if marks[r, b] != UNMARKED:
                    continue
                n = 0
                for i in range(b * t, min(b * t + t, nx)):
                    n += a[q, j, i] != 0.0
                cnt[r, b] += n


class CarpetState:
    """Changing part of a carpet: arrays of shape (nl, ny, nx) unless noted.

    ``u`` (3, nl, ny, nx) displacement from rest [m]; ``vel`` (3, nl, ny, nx)
    [m/s]; ``S`` plastic compaction [m]; ``H`` its hardening variable
    (``S^n`` or ``exp(S/s0)-1``); ``E`` excavation by shear slip [m]; ``slip``
    accumulated plastic shear slip [m]; ``px, py`` plastic offsets of the
    vertical neighbour links, ``hx, hy`` of the in-plane ones [m]; ``time`` [s].
    """

    FIELDS = ("u", "vel", "S", "H", "E", "slip", "px", "py", "hx", "hy")
    FIELDS_3D = ("u", "vel")        # the vector fields, (3, nl, ny, nx)

    def __init__(self, shape, dtype=np.float64):
        nl, ny, nx = shape
        self.u = np.zeros((3, nl, ny, nx), dtype)
        self.vel = np.zeros((3, nl, ny, nx), dtype)
        for name in self.FIELDS[2:]:
            setattr(self, name, np.zeros((nl, ny, nx), dtype))
        self.time = 0.0

    def copy(self) -> "CarpetState":
        new = CarpetState.__new__(CarpetState)
        for name in self.FIELDS:
            setattr(new, name, getattr(self, name).copy())
        new.time = self.time
        return new

    def copy_into(self, other: "CarpetState") -> None:
        for name in self.FIELDS:
            np.copyto(getattr(other, name), getattr(self, name))
        other.time = self.time

    def nbytes(self) -> int:
        return sum(getattr(self, n).nbytes for n in self.FIELDS)


def physical_memory() -> int:
    """The machine's physical memory [bytes]."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _axis_count(lo: float, hi: float, cell: float) -> int:
    """Nodes spaced ``cell`` from ``lo`` covering [lo, hi] (at least 2)."""
    return max(int(math.ceil((hi - lo) / cell - 1e-9)) + 1, 2)


def carpet_bytes(nl: int, ny: int, nx: int, dtype=np.float64) -> int:
    """Memory [bytes] of a :class:`Carpet` of ``nl`` layers on ``ny`` x ``nx``
    nodes: every array it owns, counted from what :func:`build_model` and
    :class:`Carpet` allocate (tests/test_carpet.py checks it against a real
    carpet)."""
    it = np.dtype(dtype).itemsize
    n3 = len(CarpetState.FIELDS_3D)
    # per mass: the model's rest_z, capacity, floor (float64); the state and
    # its pristine copy
    per_mass = 3 * 8 + 2 * (3 * n3 + len(CarpetState.FIELDS) - n3) * it
    # per surface node: the model's substratum and normal (3); f_ext (3);
    # the contact arrays n (3), k, c, pen, vn, f
    per_cell = (1 + 3 + 3 + 3 + 5) * 8
    # per column: x and the kernel's row buffers (2 x (5, nl)) and lf (2)
    per_col = (1 + 2 * 5 * nl + 2) * 8
    # y; lf's extra column; const; kv_l, kphia_l, preload_l; world_force
    fixed = (ny + 2 + K.N_CONST + 3 * nl + 3) * 8
    return nl * ny * nx * per_mass + ny * nx * per_cell + nx * per_col + fixed


def check_grid_size(extent, cell, dims: int = 3, layers: int = 1, dtype=np.float64, *,
                    extra_per_cell: int = 0, what: str = "soil grid") -> tuple:
    """The grid ``(ny, nx)`` a carpet over ``extent`` [m] at ``cell`` [m]
    would have, after checking that it fits in memory: a ``ValueError``
    naming the node count, the memory it needs, the memory allowed
    (:data:`MEMORY_FRACTION` of :func:`physical_memory`) and what fits,
    before anything is allocated. ``extra_per_cell`` [bytes]: what a caller
    (the coupler) adds per surface node. ``extent`` as in :func:`build_model`
    (2D: (xmin, xmax); ny = 1)."""
    cell = v.positive("cell", cell, "m")
    layers = v.positive_int("layers", layers)
    if dims not in (2, 3):
        raise ValueError(f"dims = {dims!r} is invalid: valid values are 2 (chain) and 3 (grid)")
    ext = tuple(v.finite("extent", e) for e in extent)
    if dims == 3 and len(ext) != 4 or dims == 2 and len(ext) not in (2, 4):
        raise ValueError(f"extent must be (xmin, xmax, ymin, ymax) in 3D or (xmin, xmax) in 2D, got {extent!r}")
    if ext[1] <= ext[0] or (dims == 3 and ext[3] <= ext[2]):
        raise ValueError(f"extent {extent!r} is invalid: need xmin < xmax and ymin < ymax")
    span = max(ext[1] - ext[0], ext[3] - ext[2] if dims == 3 else 0.0)
    if not math.isfinite(span / cell):
        raise ValueError(f"cell = {cell!r} m is invalid over extent {tuple(extent)!r}: "
                         f"{span:.4g} m / cell overflows; valid range is ({span / 1e300:.3g}, inf)")
    nx = _axis_count(ext[0], ext[1], cell)
    ny = _axis_count(ext[2], ext[3], cell) if dims == 3 else 1

    def need(ny_, nx_):
        return carpet_bytes(layers, ny_, nx_, dtype) + extra_per_cell * ny_ * nx_

    allowed = int(MEMORY_FRACTION * physical_memory())
    if need(ny, nx) <= allowed:
        return ny, nx
    # what fits: the cell and the extent scaled from this grid's bytes per
    # node, then checked, and shown to 3 digits rounded the safe way
    lx = ext[1] - ext[0]
    ly = ext[3] - ext[2] if dims == 3 else 0.0
    per_node = need(ny, nx) / (ny * nx)
    max_nodes = allowed / per_node

    def fits_at(c, sx, sy):
        return need(_axis_count(0.0, sy, c) if dims == 3 else 1, _axis_count(0.0, sx, c)) <= allowed

    def digits3(x, up):
        e = 10.0 ** (math.floor(math.log10(x)) - 2)
        return (math.ceil(x / e) if up else math.floor(x / e)) * e

    def tightest(x, ok, shrink):
        # step x by 0.5 % (rounding to 3 digits) to the last value that fits
        step = (lambda y: digits3(y * 0.995, up=False)) if shrink else \
            (lambda y: digits3(y * 1.005, up=True))
        back = (lambda y: digits3(y * 1.005, up=True)) if shrink else \
            (lambda y: digits3(y * 0.995, up=False))
        if ok(x):
            while ok(step(x)):
                x = step(x)
            return x
        while not ok(x):
            x = back(x)
        return x

    grow = math.sqrt(ny * nx / max_nodes) if dims == 3 else nx / max_nodes
    if not fits_at(1.0, 0.0, 0.0):
        c = side = math.nan
    else:
        c = tightest(digits3(cell * grow, up=True), lambda c_: fits_at(c_, lx, ly),
                     shrink=True)
        side = tightest(digits3(cell * max(1.0, (math.sqrt(max_nodes) if dims == 3 else max_nodes)
                                           - 1), up=False), lambda s_: fits_at(cell, s_, s_),
                        shrink=False)
    if math.isnan(c):
        fits = "nothing (not even the smallest grid, 2 x 2 nodes)"
    elif dims == 3:
        fits = (f"cell >= {c:.3g} m over this extent ({lx:.4g} m x {ly:.4g} m), or at cell "
                f"{cell:.3g} m an extent of at most {side:.3g} m x {side:.3g} m")
    else:
        fits = (f"cell >= {c:.3g} m over this extent ({lx:.4g} m), or at cell {cell:.3g} m "
                f"a length of at most {side:.3g} m")
    gib = 2.0 ** 30
    raise ValueError(
        f"{what} too big for this machine: cell = {cell!r} m over extent {tuple(extent)!r} is "
        f"{ny} x {nx} x {layers} layer(s) = {ny * nx * layers:.4g} soil masses, needing "
        f"{need(ny, nx) / gib:.4g} GiB ({per_node:.0f} bytes per surface node); allowed "
        f"{allowed / gib:.4g} GiB ({MEMORY_FRACTION:g} of the {physical_memory() / gib:.4g} GiB "
        f"physical memory). What fits: {fits}")


def lay_nodes(terrain, x0: float, y0: float, cell: float, dims: int, layers: int, grid,
              rows, cols) -> dict:
    """The static node arrays of rows ``rows = (j0, j1)``, columns ``cols =
    (i0, i1)`` of a carpet grid of ``grid = (ny, nx)`` nodes spaced ``cell``
    [m] from (``x0``, ``y0``) [m] (2D: one row at y = 0): node coordinates
    ``x, y`` [m], ``rest_z``, ``substratum``, ``normal``, ``capacity``,
    ``floor`` (as in :class:`CarpetModel`), and ``flat`` (every normal is
    (0, 0, 1)).

    Any block of the grid gets the same bits as the whole grid would have
    there: the terrain is sampled node by node, and its normals come from
    central differences on the block grown by one node on each side (the
    grid's own edges use one-sided ones, as :func:`numpy.gradient` does on
    the whole grid). The tiled storage (:mod:`mjsoil.soil.tiles`) lays its
    window's entering tiles with it."""
    ny, nx = grid
    j0, j1 = rows
    i0, i1 = cols
    pi0, pi1 = max(i0 - 1, 0), min(i1 + 1, nx)
    x = x0 + cell * np.arange(pi0, pi1)
    if dims == 3:
        pj0, pj1 = max(j0 - 1, 0), min(j1 + 1, ny)
        y = y0 + cell * np.arange(pj0, pj1)
    else:
        pj0, pj1 = 0, 1
        y = np.array([0.0])
    xx, yy = np.meshgrid(x, y)
    surf, depth = terrain.sample(xx, yy)
    surf = np.asarray(surf, float); depth = np.asarray(depth, float)
    if not np.all(np.isfinite(surf)):
        j, i = np.argwhere(~np.isfinite(surf))[0]
        raise ValueError(f"terrain {terrain.name!r} surface height is not finite at "
                         f"x = {x[i]:.4g} m, y = {y[j]:.4g} m: {surf[j, i]!r}")
    # rest normal of the terrain from central differences of the surface
    gzx = np.gradient(surf, cell, axis=1) if nx > 1 else np.zeros_like(surf)
    gzy = np.gradient(surf, cell, axis=0) if dims == 3 else np.zeros_like(surf)
    inner = (slice(j0 - pj0, j0 - pj0 + (j1 - j0)), slice(i0 - pi0, i0 - pi0 + (i1 - i0)))
    surf, depth, gzx, gzy = surf[inner], depth[inner], gzx[inner], gzy[inner]
    sub = surf - depth
    nrm = np.stack([-gzx, -gzy, np.ones_like(surf)])
    nrm /= np.linalg.norm(nrm, axis=0)
    nl = layers
    frac = (np.arange(nl) + 1.0) / nl
    rest_z = sub[None] + depth[None] * frac[:, None, None]
    capacity = np.broadcast_to(depth / nl, (nl,) + depth.shape).copy()
    floor = sub[None] - rest_z                       # uz at which a node touches rock
    # a node already at the substratum (no soil, or less than the height's
    # round-off) is rock: the kernel knows it by floor >= 0, without reading
    # its capacity
    capacity[floor >= 0.0] = 0.0
    flat = bool(np.all(nrm[0] == 0.0) and np.all(nrm[1] == 0.0) and np.all(nrm[2] == 1.0))
    return dict(x=x[inner[1]].copy(), y=y[inner[0]].copy() if dims == 3 else y, rest_z=rest_z,
                substratum=sub,
                normal=nrm, capacity=capacity, floor=floor, flat=flat)


def build_model(params: SoilParams, terrain=None, *, extent=(-1.0, 1.0, -1.0, 1.0),
                cell: float = 0.02, dims: int = 3, width: float = 0.5,
                layers: int = 1, gravity: float = 9.81, dtype=np.float64,
                extra_per_cell: int = 0, what: str = "soil grid", grid=None,
                window=None) -> CarpetModel:
    """Lay a carpet over ``terrain`` (default flat, surface z = 0, 0.3 m deep).

    ``extent`` (xmin, xmax, ymin, ymax) [m] in 3D or (xmin, xmax) in 2D;
    nodes are spaced exactly ``cell`` [m] from xmin (and ymin), and the grid
    covers the extent (its last node may lie up to one cell past it).
    ``width`` [m]: the 2D strip's width across y (centred on y = 0).
    A grid that does not fit in memory is refused first
    (:func:`check_grid_size`, for a carpet of state ``dtype`` plus
    ``extra_per_cell`` bytes per surface node, named ``what``).

    ``window`` (j0, j1, i0, i1): lay only those rows and columns of the grid
    (the tiled storage's dense window, :mod:`mjsoil.soil.tiles`), which
    then has ``grid`` (ny, nx) nodes in all (default: what covers the
    extent); the memory check is the window's.
    """
    if not isinstance(params, SoilParams):
        raise ValueError(f"params must be a SoilParams, got {type(params).__name__}")
    # the grid's arguments, and whether it fits in memory, before anything is allocated
    if window is None:
        ny, nx = check_grid_size(extent, cell, dims, layers, dtype, extra_per_cell=extra_per_cell,
                                 what=what)
        if grid is not None and tuple(grid) != (ny, nx):
            raise ValueError(f"grid = {grid!r} does not match the extent's ({ny}, {nx}) nodes")
        window = (0, ny, 0, nx)
    else:
        ny, nx = (int(a) for a in grid)
        j0, j1, i0, i1 = (int(a) for a in window)
        if not (0 <= j0 < j1 <= ny and 0 <= i0 < i1 <= nx):
            raise ValueError(f"window = {window!r} is invalid: rows and columns within the "
                             f"grid's {ny} x {nx} nodes, j0 < j1 and i0 < i1")
        c_ = v.positive("cell", cell, "m")
        check_grid_size((0.0, c_ * (i1 - i0 - 1), 0.0, c_ * (j1 - j0 - 1)) if dims == 3 else
                        (0.0, c_ * (i1 - i0 - 1)), c_, dims, layers, dtype,
                        extra_per_cell=extra_per_cell, what=what)
    cell = float(cell)
    gravity = v.positive("gravity", gravity, "m/s^2")
    terrain = _terrain.flat() if terrain is None else _terrain.get(terrain)
    ext = tuple(float(e) for e in extent)
    if dims == 3:
        dy = cell
    else:
        dy = v.positive("width", width, "m")
    dx = cell
    lay = lay_nodes(terrain, ext[0], ext[2] if dims == 3 else 0.0, cell, dims, layers,
                    (ny, nx), window[:2], window[2:])

    p = params
    nl = layers
    area = dx * dy
    mass = p.areal_density * area
    kv = p.k_vert * area * nl                        # layers in series keep k_vert
    if p.hardening == "power":
        kphia = p.k_phi * area * nl ** p.n           # each layer takes 1/nl of the sinkage
        s0 = 1.0
    else:
        kphia = p.p0 * area
        s0 = p.s0 / nl
    iso = math.pi / 4 if dims == 3 else 1.0          # mean staircase/true edge length on a grid
    gxl = p.g_shear * dy / dx
    gyl = p.g_shear * dx / dy if dims == 3 else 0.0
    kpx = p.k_plane * dy / dx
    kpy = p.k_plane * dx / dy if dims == 3 else 0.0
    c = np.zeros(K.N_CONST)
    c[K.C_MASS] = mass
    c[K.C_AREA] = area
    c[K.C_G] = gravity
    c[K.C_KH] = p.k_horiz * area
    c[K.C_COHA] = p.cohesion * area
    c[K.C_TANPHI] = p.tan_phi
    c[K.C_TENSA] = p.tension * area
    c[K.C_GX] = gxl
    c[K.C_GY] = gyl
    c[K.C_CAPX] = iso * 0.5 * p.k_c * dy
    c[K.C_CAPY] = iso * 0.5 * p.k_c * dx if dims == 3 else 0.0
    c[K.C_DX] = 2 * p.zeta_link * math.sqrt(gxl * mass)
    c[K.C_DY] = 2 * p.zeta_link * math.sqrt(gyl * mass)
    c[K.C_KPX] = kpx
    c[K.C_KPY] = kpy
    c[K.C_HCAPX] = p.cohesion * p.layer_thickness * dy
    c[K.C_HCAPY] = p.cohesion * p.layer_thickness * dx if dims == 3 else 0.0
    c[K.C_GAMV] = 2 * p.zeta_vert * math.sqrt(kv / mass)
    c[K.C_GAMH] = 2 * p.zeta_horiz * math.sqrt(p.k_horiz * area / mass)
    c[K.C_DIG] = p.dig
    c[K.C_N] = p.n
    c[K.C_S0] = s0
    c[K.C_EXPO] = 1.0 if p.hardening == "exponential" else 0.0
    c[K.C_VMAX] = V_DIVERGED
    c[K.C_FLAT] = 1.0 if lay.pop("flat") else 0.0
    preload = mass * gravity * (nl - np.arange(nl, dtype=float))
    arrs = dict(const=c, kv_l=np.full(nl, kv), kphia_l=np.full(nl, kphia), preload_l=preload,
                **lay)
    for a in arrs.values():
        a.setflags(write=False)
    return CarpetModel(params=p, dims=dims, dx=dx, dy=dy, gravity=gravity, terrain=terrain, **arrs)


class Carpet:
    """A plastic carpet you can press, drive on and query.

    >>> soil = Carpet("dry_sand", extent=(-1, 1, -1, 1), cell=0.02)
    >>> soil.f_ext[2, 50, 50] = -100.0      # push one surface mass down [N]
    >>> soil.step(0.01)                      # substeps chosen from the bound

    ``params``: a preset name or :class:`SoilParams`. ``terrain``: a
    :class:`mjsoil.soil.terrain.Terrain` or name. See :func:`build_model` for the
    grid arguments (and the memory check's ``extra_per_cell``, ``what``); ``dtype`` float64 (default) or float32 for the state
    (half the memory traffic, ~1e-7 relative round-off). ``f_ext`` (3, ny, nx) [N] is the external force on the
    surface masses; it persists between steps (like MuJoCo's
    ``xfrc_applied``): overwrite it.
    """

    def __init__(self, params="dry_sand", terrain=None, *, extent=(-1.0, 1.0, -1.0, 1.0),
                 cell=0.02, dims=3, width=0.5, layers=1, gravity=9.81, dtype=np.float64,
                 extra_per_cell=0, what="soil grid", grid=None, window=None):
        if np.dtype(dtype) not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype = {dtype!r} is invalid: valid are float64 and float32")
        if isinstance(params, str):
            from . import presets
            params = presets.get(params)
        self.model = build_model(params, terrain, extent=extent, cell=cell, dims=dims,
                                 width=width, layers=layers, gravity=gravity, dtype=dtype,
                                 extra_per_cell=extra_per_cell, what=what, grid=grid,
                                 window=window)
        m = self.model
        #: the tiled storage (:class:`mjsoil.soil.tiles.TileStore`) whose dense
        #: window this carpet is, or None (dense: the carpet is the whole soil)
        self.tiles = None
        self.dtype = np.dtype(dtype)
        self.state = CarpetState((m.nl, m.ny, m.nx), self.dtype)
        self._pristine = self.state.copy()
        self.f_ext = np.zeros((3, m.ny, m.nx))
        self.world_force = np.zeros(3)   # force of anchors/substratum on the soil, last step [N]
        # implicit contacts of the surface masses (see carpet_region): written by
        # whoever presses the soil (a plate, the MuJoCo coupler)
        shp = (m.ny, m.nx)
        self.contact = dict(n=np.zeros((3,) + shp), k=np.zeros(shp), c=np.zeros(shp),
                            pen=np.zeros(shp), vn=np.zeros(shp), f=np.zeros(shp))
        self._bufc = np.zeros((5, m.nl, m.nx))
        self._bufn = np.zeros((5, m.nl, m.nx))
        self._lf = np.zeros((2, m.nx + 1))
        self._dt_stable = m.stable_dt()

    # -- time stepping ---------------------------------------------------
    @property
    def dt_stable(self) -> float:
        """Stability bound of the carpet alone [s]."""
        return self._dt_stable

    def substeps_for(self, dt: float, extra_stiffness_per_area: float = 0.0) -> int:
        """Number of equal substeps the carpet takes for a step ``dt`` [s]."""
        bound = self.model.stable_dt(extra_stiffness_per_area)
        return max(1, int(math.ceil(dt / (SAFETY * bound) - 1e-12)))

    def step(self, dt: float, substeps: int | None = None) -> None:
        """Advance by ``dt`` [s] in ``substeps`` equal steps (default: the
        fewest the stability bound allows). Forcing too few substeps is an
        error, not a silent change."""
        dt, substeps, h = v.substeps(dt, substeps, self._dt_stable, "carpet",
                                     f"omega_max = {self.model.omega_max():.4g} rad/s", SAFETY)
        self.world_force[:] = 0.0
        for _ in range(substeps):
            self._substep(h)
        self.world_force /= substeps

    def _substep(self, h: float) -> None:
        m = self.model
        # the kernel adds the world's force of the step to world_force
        bad = K.carpet_region(h, self.kernel_args(), 0, m.ny, 0, m.nx, self.world_force)
        self.state.time += h
        self._check(bad, h)

    def kernel_args(self) -> tuple:
        """The arrays :func:`carpet_region` works on (views, not copies)."""
        m, s, ct = self.model, self.state, self.contact
        return (m.const, m.kv_l, m.kphia_l, m.preload_l, m.normal, m.capacity, m.floor,
                s.u, s.vel, s.S, s.H, s.E, s.slip, s.px, s.py, s.hx, s.hy, self.f_ext,
                ct["n"], ct["k"], ct["c"], ct["pen"], ct["vn"], ct["f"],
                self._bufc, self._bufn, self._lf)

    def substep_region(self, h: float, j0: int, j1: int, i0: int, i1: int) -> None:
        """One step of ``h`` seconds of the masses in rows ``j0:j1``, columns
        ``i0:i1`` only (an active domain); the rest of the soil sleeps. The
        domain's border is a free edge: keep it a few cells away from any
        load. The caller is responsible for ``h`` being stable."""
        diag = np.zeros(3)
        bad = carpet_region(h, self.kernel_args(), j0, j1, i0, i1, diag)
        self.world_force += diag
        self._check(bad, h)

    def _check(self, bad: int, h: float) -> None:
        """Raise for what the kernel reported: arrays of mismatched shapes
        (e.g. an ``f_ext`` replaced by one of another shape), or a mass that
        diverged (flat index ``bad`` >= 0)."""
        if bad == K.BAD_SHAPES:
            m = self.model
            raise ValueError(f"carpet_region: the carpet's arrays have mismatched shapes "
                             f"(node arrays {self.state.S.shape}, surface arrays "
                             f"{(m.ny, m.nx)}, f_ext (3, {m.ny}, {m.nx}); f_ext is "
                             f"{self.f_ext.shape})")
        if bad >= 0:
            self._diverged(bad, h)

    def _diverged(self, flat: int, h: float):
        m = self.model
        l, rem = divmod(flat, m.ny * m.nx)
        j, i = divmod(rem, m.nx)
        sp = float(np.abs(self.state.vel[:, l, j, i]).sum())
        raise SoilDivergenceError(
            f"soil diverged at t = {self.state.time:.4f} s: mass (layer {l}, row {j}, col {i}) at "
            f"x = {m.x[i]:.3f} m, y = {m.y[j]:.3f} m moves at {sp:.3g} m/s (limit {V_DIVERGED} m/s). "
            f"Step {h:.3g} s vs stability bound {self._dt_stable:.3g} s of the soil alone; "
            f"an external force (|f_ext| max {np.abs(self.f_ext).max():.3g} N) may be too stiff "
            f"for this step: lower the time step, the contact stiffness or k_vert")

    # -- state -----------------------------------------------------------
    def reset(self) -> None:
        """Back to the pristine, unmarked soil (external forces cleared)."""
        self._pristine.copy_into(self.state)
        self.f_ext[:] = 0.0
        for a in self.contact.values():
            a[...] = 0.0
        if self.tiles is not None:
            self.tiles.reset()

    def snapshot(self) -> CarpetState:
        """A copy of the whole state (restore it with :meth:`restore`)."""
        if self.tiles is not None:
            raise ValueError("snapshot() of a tiled soil is not supported: its state is the "
                             "window's plus the tile store's (use storage='dense')")
        return self.state.copy()

    def restore(self, snap: CarpetState) -> None:
        snap.copy_into(self.state)

    # -- queries ---------------------------------------------------------
    def surface(self) -> np.ndarray:
        """Current surface height of the top masses, (ny, nx) [m] (a copy)."""
        return self.model.rest_z[-1] + self.state.u[2, -1]

    def sinkage(self) -> np.ndarray:
        """Rest surface minus current surface, (ny, nx) [m]; > 0 where sunk."""
        return -self.state.u[2, -1].copy() if self.model.nl == 1 else \
            self.model.rest_z[-1] - self.surface()

    def plastic_deformation(self) -> np.ndarray:
        """Permanent lowering of the surface along the normal, (ny, nx) [m]:
        compaction plus excavation, summed over the layers."""
        s = self.state
        return (s.S + s.E).sum(axis=0)

    def height(self, x, y=None) -> np.ndarray:
        """Surface height [m] at points (x, y) [m], bilinear between masses
        (2D: along x only; ``y`` is ignored). On a tiled soil, anywhere on
        its grid: the window, the stored tiles, the untouched terrain."""
        if self.tiles is not None:
            return self.tiles.height(x, y)
        m = self.model
        z = self.surface()
        x = np.asarray(x, float)
        fx = np.clip((x - m.x[0]) / m.dx, 0.0, m.nx - 1.000001)
        i0 = fx.astype(int); tx = fx - i0
        if m.dims == 2:
            row = z[0]
            return row[i0] * (1 - tx) + row[i0 + 1] * tx
        y = np.asarray(y, float)
        fy = np.clip((y - m.y[0]) / m.dy, 0.0, m.ny - 1.000001)
        j0 = fy.astype(int); ty = fy - j0
        return ((z[j0, i0] * (1 - tx) + z[j0, i0 + 1] * tx) * (1 - ty)
                + (z[j0 + 1, i0] * (1 - tx) + z[j0 + 1, i0 + 1] * tx) * ty)

    def momentum(self) -> np.ndarray:
        """Total linear momentum of the soil masses [kg m/s]."""
        return self.model.node_mass * self.state.vel.reshape(3, -1).sum(axis=1)

    def mark_nonzero(self, marks, tile=32) -> None:
        """``marks[a, b] = MARK_NEW`` (uint8, tile rows x tile columns of
        ``tile`` nodes) for each tile ``UNMARKED`` whose state is not 0
        somewhere (a pass over the unmarked tiles; the marked ones left as
        they are)."""
        s = self.state
        cnt = np.zeros(marks.shape, np.int64)
        for name in s.FIELDS:
            a = getattr(s, name)
            _count_nonzero_tiles(a.reshape((-1,) + a.shape[-2:]), int(tile), marks, cnt)
        marks[(cnt > 0) & (marks == UNMARKED)] = MARK_NEW

    def kinetic_energy(self) -> float:
        return 0.5 * self.model.node_mass * float((self.state.vel ** 2).sum())

    def mechanical_energy(self, region=None, marks=None, tile=32, cache=None) -> float:
        """Kinetic + elastic + potential energy of the soil [J], from its
        rest state (0 there): see :func:`mechanical_energy`. A passive soil's
        mechanical energy grows only by the work external forces do on it.
        ``region`` (j0, j1, i0, i1): of those rows and columns only (the
        links to the nodes around them left out). ``marks`` (uint8, tile
        rows x tile columns of ``tile`` nodes): the tiles whose state may be
        non-zero (:func:`mechanical_energy_tiles`; the others hold the zero
        state): the whole soil's energy, a pass over those tiles only;
        ``cache`` (float64, the marks' shape) [J]: the tiles' sums of the
        last call, summed again only where marked ``MARK_NEW`` since (the
        marks then become ``MARK_SUMMED``)."""
        m, s = self.model, self.state
        if marks is not None:
            if region is not None:
                raise ValueError("mechanical_energy: give region or marks, not both")
            fresh = cache is None
            if fresh:
                cache = np.zeros(marks.shape)
            elif cache.shape != marks.shape or cache.dtype != np.float64:
                raise ValueError(f"mechanical_energy: cache {cache.shape} {cache.dtype}, "
                                 f"marks {marks.shape}: float64 of the marks' shape")
            return mechanical_energy_tiles(m.const, m.kv_l, m.kphia_l, m.preload_l, m.normal,
                                           m.capacity, s.u, s.vel, s.S, s.H, s.E, s.px, s.py,
                                           s.hx, s.hy, m.dims == 3, m.gravity, marks, int(tile),
                                           cache, fresh)
        if region is None:
            return mechanical_energy(m.const, m.kv_l, m.kphia_l, m.preload_l, m.normal,
                                     m.capacity, s.u, s.vel, s.S, s.H, s.E, s.px, s.py, s.hx,
                                     s.hy, m.dims == 3, m.gravity)
        j0, j1, i0, i1 = region
        r = (slice(j0, j1), slice(i0, i1))
        v2 = lambda a: a[(slice(None),) + r]               # noqa: E731
        v3 = lambda a: a[(slice(None), slice(None)) + r]   # noqa: E731
        return mechanical_energy(m.const, m.kv_l, m.kphia_l, m.preload_l, v2(m.normal),
                                 v2(m.capacity), v3(s.u), v3(s.vel), v2(s.S), v2(s.H), v2(s.E),
                                 v2(s.px), v2(s.py), v2(s.hx), v2(s.hy), m.dims == 3, m.gravity)
