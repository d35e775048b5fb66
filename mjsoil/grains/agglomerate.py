"""An agglomerate: grains as point masses in a box with a rigid floor and side
walls, under gravity, advanced by symplectic Euler (paper §4).

:class:`Agglomerate` owns the state (positions, velocities, the neighbour
list), validates input and calls the kernels of :mod:`mjsoil.grains._kernel`.
The neighbour list (a Verlet list built through cell lists) holds every pair
within the longest breaking threshold plus a skin, and is rebuilt as soon as a
grain has moved half a skin: bonds break and form freely (variable topology).
"""
from __future__ import annotations

import math

import numpy as np

from .. import _validate as v
from ..soil.carpet import SoilDivergenceError
from . import _kernel as K
from .params import GrainParams, max_slope, pair_profile

#: speed [m/s] above which a grain is declared diverged
V_DIVERGED = 200.0
#: fraction of the stability bound used when the agglomerate picks its substeps
SAFETY = 0.9
#: contacts a grain can have at most (close packing), for the stability bound
MAX_CONTACTS = {2: 6, 3: 12}


def stable_dt(stiffness: float, viscosity: float, mass: float, contacts: int,
              extra_stiffness: float = 0.0) -> float:
    """Stability bound [s] of symplectic Euler for grains of ``mass`` [kg]
    with up to ``contacts`` springs of ``stiffness`` [N/m] and dampers of
    ``viscosity`` [N s/m] each, plus ``extra_stiffness`` [N/m] to a fixed
    body. Gershgorin bounds the network's highest ``omega^2`` by
    ``a = (2 n k + k_extra)/m`` and its damping rate by ``b = 2 n z/m``;
    ``x'' + b x' + a x = 0`` stepped by symplectic Euler is stable for
    ``h^2 a + 2 h b < 4``, i.e. ``h < (sqrt(b^2 + 4a) - b)/a``."""
    a = (2.0 * contacts * stiffness + extra_stiffness) / mass
    b = 2.0 * contacts * viscosity / mass
    return (math.sqrt(b * b + 4.0 * a) - b) / a


class Agglomerate:
    """Grains of one or two kinds in the box ``lo``–``hi`` [m].

    ``pos`` (n, dim) [m]: initial positions, ``dim`` 2 (x, z) or 3 (x, y, z);
    ``kinds``: the grain kinds (one :class:`GrainParams` or a sequence of
    them); ``typ`` (n,) the kind of each grain (default all 0); ``vel``
    (n, dim) [m/s] (default at rest). The floor is ``z = lo[-1]``, side walls
    at ``lo``/``hi`` along the horizontal axes; the top ``hi[-1]`` only sizes
    the cell grid (grains may go above it). ``gravity`` [m/s^2] points down
    the last axis.

    >>> ag = Agglomerate.bed(GrainParams.from_material(0.002, 2650, 0, 30),
    ...                      dims=2, extent=(0, 0.04), depth=0.01)
    >>> ag.step(1e-3)                      # substeps chosen from the bound
    """

    def __init__(self, kinds, pos, lo, hi, *, typ=None, vel=None, gravity: float = 9.81,
                 skin: float | None = None):
        kinds = (kinds,) if isinstance(kinds, GrainParams) else tuple(kinds)
        if not kinds or not all(isinstance(k, GrainParams) for k in kinds):
            raise ValueError(f"kinds must be GrainParams or a sequence of them, got {kinds!r}")
        self.kinds = kinds
        pos = np.asarray(pos, float)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3) or pos.shape[0] < 1:
            raise ValueError(f"pos must have shape (n, 2) or (n, 3), got {pos.shape}")
        n, dim = pos.shape
        self.dims = dim
        pos = v.finite_array("pos", pos)
        self.lo = v.finite_array("lo", lo, (dim,))
        self.hi = v.finite_array("hi", hi, (dim,))
        if not np.all(self.hi > self.lo):
            raise ValueError(f"hi = {self.hi.tolist()} must exceed lo = {self.lo.tolist()} "
                             f"on every axis")
        typ = np.zeros(n, np.int64) if typ is None else np.asarray(typ)
        if typ.shape != (n,) or not np.issubdtype(typ.dtype, np.integer) \
                or typ.min() < 0 or typ.max() >= len(kinds):
            raise ValueError(f"typ must be (n,) = ({n},) integers in [0, {len(kinds) - 1}], "
                             f"got shape {typ.shape}, dtype {typ.dtype}")
        self.typ = typ.astype(np.int64)
        self.gravity = v.nonnegative("gravity", gravity, "m/s^2")
        vel = np.zeros_like(pos) if vel is None else v.finite_array("vel", vel, pos.shape)

        # per-kind and per-pair tables
        nk = len(kinds)
        self.rad = np.array([kinds[t].radius for t in self.typ])
        self.mass = np.array([kinds[t].mass for t in self.typ])
        self.inv_mass = 1.0 / self.mass
        self.ptab = np.arange(nk * nk, dtype=np.int64).reshape(nk, nk)
        rows = [pair_profile(kinds[a], kinds[b]) for a in range(nk) for b in range(nk)]
        self.law = np.array([r[0] for r in rows], np.int64)
        self.prof_d = np.array([r[1] for r in rows])
        self.prof_f = np.array([r[2] for r in rows])
        self.kcol = np.array([r[3] for r in rows])
        self.zn = np.array([r[4] for r in rows])
        self.mu = np.array([r[5] for r in rows])
        self.gt = np.array([r[6] for r in rows])
        self.kt = np.array([r[7] for r in rows])
        self.kw = np.array([k.stiffness for k in kinds])
        self.zw = np.array([k.damping for k in kinds])
        self.muw = np.array([k.friction for k in kinds])
        self.gtw = np.array([k.tangential_damping for k in kinds])
        self.ktw = np.array([k.tangential_stiffness for k in kinds])
        self.reach = float(self.prof_d[:, -1].max())
        r_min = min(k.radius for k in kinds)
        self.skin = v.positive("skin", skin, "m") if skin is not None else 0.2 * r_min
        k_max = max(max_slope(d, f) for d, f in zip(self.prof_d, self.prof_f))
        # a contact's stiffness block k n n^T + kt (1 - n n^T) has norm max(k, kt)
        k_max = max(k_max, float(self.kw.max()), float(self.kt.max()))
        self._k_max = k_max
        self._c_max = float(max(self.zn.max(), self.gt.max(), self.zw.max(), self.gtw.max()))
        self._m_min = float(self.mass.min())
        self._dt_stable = self.stable_dt()

        self._nxt = np.zeros(n, np.int64)
        self._head = np.zeros(1, np.int64)
        self._pairs = np.zeros((max(16, 8 * n), 2), K.PAIR_DTYPE)
        self._npairs = 0
        #: tangential stretch of each listed pair [m], and of each grain against each wall
        self._hist = np.zeros((self._pairs.shape[0], dim))
        self._whist = np.zeros((n, 2 * dim, dim))
        #: the grains near a wall at the last rebuild (the walls' loop visits only them)
        self._wall_idx = np.arange(n, dtype=K.PAIR_DTYPE)
        self._n_wall = n
        self._check_overlap(pos)
        self.pos = pos.copy()
        self.vel = vel.copy()
        self.time = 0.0
        #: external force on each grain [N], added every substep (the coupler's)
        self.f_ext = np.zeros_like(self.pos)
        #: mean force of the grains on the floor and walls over the last step [N]
        self.wall_force = np.zeros(dim)
        self._force = np.zeros_like(self.pos)
        self._ref = self.pos.copy()
        self._buf = np.zeros(K.BLOCK_SCRATCH)
        self._pristine = None
        self.rebuild()
        self._pristine = self.snapshot()

    # -- construction ------------------------------------------------------
    @classmethod
    def bed(cls, kinds, *, dims: int = 2, extent=(0.0, 0.1), depth: float = 0.05,
            fractions=None, seed: int = 0, floor: float = 0.0, spacing: float = 1.0,
            jitter: float = 0.0, lattice: str = "hex", **kw) -> "Agglomerate":
        """A bed ``depth`` [m] deep on the floor ``z = floor`` [m], filling
        ``extent`` [m] (``(x0, x1)`` in 2D,
        ``(x0, x1, y0, y1)`` in 3D), grains on a lattice ``spacing`` largest
        diameters apart (``lattice="hex"``: hexagonal rows in 2D, offset
        layers in 3D; ``"cubic"``: a square / cubic grid), each of kind ``t``
        with probability ``fractions[t]`` (seeded), at rest. Not settled:
        call :meth:`settle`. ``spacing`` > 1 with ``jitter`` in
        (0, 1/sqrt(3)] moves each grain by up to ``jitter (spacing - 1) d / 2``
        along each axis (seeded; no two grains overlap). Poured from a
        jittered cubic grid (spacing 1.15, jitter 0.45) a 3D bed settles to a
        random loose packing, solid fraction 0.55-0.57 (measured), like
        poured sand; the hex lattice settles dense and ordered (0.65 jittered,
        0.72 not)."""
        kinds = (kinds,) if isinstance(kinds, GrainParams) else tuple(kinds)
        dims = v.choice("dims", dims, (2, 3))
        extent = v.finite_array("extent", extent, (2 * (dims - 1),))
        depth = v.positive("depth", depth, "m")
        floor = v.finite("floor", floor)
        fr = np.full(len(kinds), 1.0 / len(kinds)) if fractions is None \
            else v.finite_array("fractions", fractions, (len(kinds),))
        if np.any(fr < 0) or not fr.sum() > 0:
            raise ValueError(f"fractions = {fr.tolist()} must be >= 0 with a positive sum")
        spacing = v.in_range("spacing", spacing, 1.0, math.inf)
        jitter = v.in_range("jitter", jitter, 0.0, 1.0 / math.sqrt(3))
        r = max(k.radius for k in kinds) * spacing
        d = 2.0 * r
        spans = [(extent[2 * a], extent[2 * a + 1]) for a in range(dims - 1)]
        for a, (l, h) in enumerate(spans):
            if not h - l >= 2 * d:
                raise ValueError(f"extent along axis {a} is {h - l:.4g} m: must hold two "
                                 f"grains of diameter {d:.4g} m")
        lattice = v.choice("lattice", lattice, ("hex", "cubic"))
        rise = 1.0 if lattice == "cubic" else (math.sqrt(3) / 2 if dims == 2 else math.sqrt(2) / 2)
        rows = max(1, int((depth - d) / (d * rise)) + 1)
        pts = []
        for k in range(rows):
            z = floor + r + k * d * rise
            off = 0.5 * d if k % 2 and lattice == "hex" else 0.0
            axes = []
            for l, h in spans:
                m = int((h - l - d - off) / d) + 1
                axes.append(l + r + off + d * np.arange(m))
            for c in np.array(np.meshgrid(*axes, indexing="ij")).reshape(dims - 1, -1).T:
                pts.append([*c, z])
        pos = np.array(pts)
        rng = np.random.default_rng(seed)
        typ = rng.choice(len(kinds), size=len(pos), p=fr / fr.sum())
        if jitter > 0.0:
            pos += rng.uniform(-1.0, 1.0, pos.shape) * (jitter * (d - d / spacing) / 2)
        lo = np.array([*[s[0] for s in spans], floor])
        hi = np.array([*[s[1] for s in spans], floor + 2.0 * depth + d])
        return cls(kinds, pos, lo, hi, typ=typ, **kw)

    def _check_overlap(self, pos) -> None:
        """Two grains closer than half their hard core's reach would be blown
        apart at the first step: an error, not a silent explosion."""
        out = np.flatnonzero(np.any(pos[:, :-1] < self.lo[:-1], axis=1)
                             | np.any(pos[:, :-1] > self.hi[:-1], axis=1)
                             | (pos[:, -1] < self.lo[-1]))
        if len(out):
            raise ValueError(f"grain {out[0]} at {pos[out[0]].tolist()} is outside the box "
                             f"lo = {self.lo.tolist()}, hi = {self.hi.tolist()} (floor and walls)")
        self.rebuild_pairs(pos)
        p = self._pairs[:self._npairs]
        if not len(p):
            return
        dist = np.linalg.norm(pos[p[:, 1]] - pos[p[:, 0]], axis=1)
        core = self.prof_d[self.ptab[self.typ[p[:, 0]], self.typ[p[:, 1]]]]
        # the hard core starts where the repulsion does: the first zero of the profile
        r_core = np.where(self.law[self.ptab[self.typ[p[:, 0]], self.typ[p[:, 1]]]] == 0,
                          core[:, -1], core[:, 1])
        bad = np.flatnonzero(dist < 0.5 * r_core)
        if len(bad):
            b = bad[0]
            i, j = p[b]
            raise ValueError(f"grains {i} at {pos[i].tolist()} and {j} at {pos[j].tolist()} "
                             f"overlap: {dist[b]:.4g} m apart, closer than half their contact "
                             f"distance {r_core[b]:.4g} m (beyond the repulsion's reach)")

    # -- neighbour list ----------------------------------------------------
    def rebuild_pairs(self, pos) -> None:
        cutoff = self.reach + self.skin
        nc = np.maximum(1, ((self.hi - self.lo) / cutoff).astype(int))
        if self._head.shape[0] < int(np.prod(nc)):
            self._head = np.zeros(int(np.prod(nc)), np.int64)
        while True:
            n = K.cell_pairs(pos, cutoff, self.lo, self.hi, self._head, self._nxt, self._pairs)
            if n <= self._pairs.shape[0]:
                break
            self._pairs = np.zeros((2 * n, 2), K.PAIR_DTYPE)
        self._npairs = n

    def rebuild(self) -> None:
        """Rebuild the neighbour list at the current positions; each pair
        still listed keeps its tangential stretch."""
        old, old_n, old_h = self._pairs.copy(), self._npairs, self._hist
        self.rebuild_pairs(self.pos)
        self._hist = np.zeros((self._pairs.shape[0], self.dims))
        K.carry_history(old, old_n, old_h, self.n, self._pairs, self._npairs, self._hist)
        self._ref[:] = self.pos
        # A grain moves at most half a skin before the next rebuild, so one
        # farther than its radius plus that (and a margin for round-off) from
        # every wall touches none till then: the walls' loop skips it, and its
        # stretch against the walls is zero (the contact let go).
        p, lo, hi = self.pos, self.lo, self.hi
        gap = p[:, -1] - lo[-1]
        for a in range(self.dims - 1):
            gap = np.minimum(gap, np.minimum(p[:, a] - lo[a], hi[a] - p[:, a]))
        far = gap >= self.rad + 0.51 * self.skin
        near = np.flatnonzero(~far)
        self._wall_idx[:len(near)] = near
        self._n_wall = len(near)
        self._whist[far] = 0.0

    @property
    def pairs(self) -> np.ndarray:
        """Pairs ``(i, j)``, ``i < j``, of the neighbour list (a copy, int64)."""
        return self._pairs[:self._npairs].astype(np.int64)

    # -- time stepping -----------------------------------------------------
    def stable_dt(self, extra_stiffness: float = 0.0) -> float:
        """Stability bound [s] of the grains, with ``extra_stiffness`` [N/m]
        more on a grain (a contact with a body)."""
        n = MAX_CONTACTS[self.dims] + 1               # neighbours and a wall
        return stable_dt(self._k_max, self._c_max, self._m_min, n, extra_stiffness)

    @property
    def dt_stable(self) -> float:
        return self._dt_stable

    def step(self, dt: float, substeps: int | None = None) -> None:
        """Advance by ``dt`` [s] in ``substeps`` equal steps (default: the
        fewest the stability bound allows); :attr:`f_ext` acts throughout."""
        dt, substeps, h = v.substeps(dt, substeps, self._dt_stable, "agglomerate",
                                     f"stiffest law {self._k_max:.4g} N/m on "
                                     f"{self._m_min:.4g} kg grains", SAFETY)
        done = np.zeros(1, np.int64)
        reaction = np.zeros(self.dims)
        while done[0] < substeps:
            bad = K.advance(h, substeps - done[0], self.pos, self.vel, self.rad,
                            self.inv_mass, self.typ, self.gravity, self.f_ext, self._pairs,
                            self._npairs, self.ptab, self.law, self.prof_d, self.prof_f,
                            self.kcol, self.zn, self.mu, self.gt, self.kt, self._hist,
                            self.lo, self.hi, self.kw, self.zw, self.muw, self.gtw, self.ktw,
                            self._whist, self._wall_idx, self._n_wall, self._ref,
                            0.5 * self.skin, V_DIVERGED,
                            self._force, reaction, done, self._buf)
            if bad >= 0:
                self._diverged(bad, h)
            if bad == K.REBUILD:
                self.rebuild()
        self.time += dt
        self.wall_force = reaction / substeps

    def _diverged(self, i: int, h: float):
        sp = float(np.linalg.norm(self.vel[i]))
        raise SoilDivergenceError(
            f"agglomerate diverged near t = {self.time:.4f} s: grain {i} (kind {self.typ[i]}) "
            f"at {np.round(self.pos[i], 5).tolist()} m moves at {sp:.3g} m/s (limit "
            f"{V_DIVERGED} m/s). Step {h:.3g} s vs stability bound {self._dt_stable:.3g} s "
            f"of the grains alone; an external force (|f_ext| max "
            f"{np.abs(self.f_ext).max():.3g} N) may be too stiff for this step")

    def settle(self, duration: float = 0.3, dt: float = 1e-3) -> None:
        """Let the bed fall and come to rest under gravity for ``duration`` [s]."""
        t = 0.0
        while t < duration - 1e-12:
            self.step(dt)
            t += dt
        self._pristine = self.snapshot()

    # -- state -------------------------------------------------------------
    def snapshot(self):
        """A copy of the state (positions, velocities, time, contact stretches)."""
        return (self.pos.copy(), self.vel.copy(), self.time, self._pairs[:self._npairs].copy(),
                self._hist[:self._npairs].copy(), self._whist.copy())

    def restore(self, snap) -> None:
        pos, vel, time, pairs, hist, whist = snap
        self.pos[:], self.vel[:], self.time = pos, vel, time
        self._whist[:] = whist
        self._pairs, self._npairs, self._hist = pairs.copy(), len(pairs), hist.copy()
        if len(pairs) == 0:
            self._pairs = np.zeros((16, 2), K.PAIR_DTYPE)
            self._hist = np.zeros((16, self.dims))
        self.rebuild()

    def reset(self) -> None:
        """Back to the pristine (last settled or initial) bed, forces cleared."""
        self.restore(self._pristine)
        self.time = 0.0
        self.f_ext[:] = 0.0

    # -- queries -----------------------------------------------------------
    def height(self, x, y=None) -> np.ndarray:
        """Top of the bed [m] at ``x`` (2D) or ``(x, y)`` (3D) [m]: the
        highest grain surface over the point, the floor where none is."""
        x = np.atleast_1d(np.asarray(x, float))
        if self.dims == 2:
            dx2 = (x[:, None] - self.pos[None, :, 0]) ** 2
        else:
            y = np.atleast_1d(np.asarray(y, float))
            dx2 = (x[:, None] - self.pos[None, :, 0]) ** 2 + (y[:, None] - self.pos[None, :, 1]) ** 2
        r2 = self.rad[None, :] ** 2
        top = np.where(dx2 < r2, self.pos[None, :, -1] + np.sqrt(np.maximum(r2 - dx2, 0.0)),
                       self.lo[-1])
        return top.max(axis=1)

    def momentum(self) -> np.ndarray:
        """Total linear momentum of the grains [kg m/s]."""
        return (self.mass[:, None] * self.vel).sum(axis=0)

    def kinetic_energy(self) -> float:
        return 0.5 * float((self.mass[:, None] * self.vel ** 2).sum())

    @property
    def n(self) -> int:
        return self.pos.shape[0]
