"""Modal analysis of the refinement surface (paper §7.2c) — a design tool.

This is *not* part of the model: the surface integrates its masses and links
directly (:mod:`mjsoil.refinement`). It is the way the paper analyses the
produced phenomena and chooses the parameters.

Without contacts, the surface's equation of motion is (paper Eq. 3)

    M X'' + Z X' + K X = F,   K = k_g I + k_p L,   Z = z_g I + z_p L,

with ``L`` the 4-neighbour graph Laplacian of the grid. The surface's edge
masses simply have fewer links (a free edge), so ``L`` is the Laplacian with
free (Neumann) boundaries, whose eigenvectors are separable cosines and whose
eigenvalues are known in closed form for an ``n x m`` grid:

    λ_pq = 4 sin²(π p / 2n) + 4 sin²(π q / 2m),   0 <= p < n, 0 <= q < m,

so every λ lies in [0, 8) (in [0, 4) on a chain). ``M = m I`` and ``K, Z``
commute (the surface is homogeneous), so each mode is an independent damped
oscillator (paper Eq. 4):

    k_i = k_g + λ_i k_p,   z_i = z_g + λ_i z_p,   ζ_i = z_i / (2 sqrt(k_i m)).

High λ are the small-scale deformations (the sharp edges of a fresh trace),
low λ the global shape of the trace.

The numbers below also describe the *integrated* scheme (symplectic Euler,
neighbour viscosity explicit, ground viscosity implicit, see
:mod:`mjsoil.refinement`): :func:`stable_dt_mode` is the exact stability
bound of one mode, :func:`discrete_zeta` the damping ratio a mode really has
when sampled at ``dt``, and :func:`critical_mass` the mass that makes the
highest mode critically damped, in continuous time or as run at ``dt``.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from . import _validate as v

#: the paper's sampling rate [Hz] (§7.2c, Fig. 15)
PAPER_RATE = 150.0
#: the paper's refinement grid (§8)
PAPER_SHAPE = (175, 175)

_PARAM_FIELDS = ("k_g", "z_g", "k_p", "z_p", "k_c", "z_c", "r_c")


# -- the Laplacian --------------------------------------------------------

def _shape(shape) -> tuple:
    """(n, m) from an (n, m) tuple or a chain length n (-> (1, n))."""
    if isinstance(shape, (int, np.integer)) and not isinstance(shape, bool):
        shape = (1, int(shape))
    shape = tuple(shape)
    if len(shape) == 1:
        shape = (1,) + shape
    if len(shape) != 2:
        raise ValueError(f"shape must be (n, m) or a chain length, got {shape!r}")
    n = v.positive_int("shape[0]", shape[0])
    m = v.positive_int("shape[1]", shape[1])
    return n, m


def eigenvalues(shape) -> np.ndarray:
    """λ_pq of the free-boundary 4-neighbour Laplacian, (n, m), exact.

    ``shape`` (n, m), or an int n for a chain of n masses (returned as (1, n)).
    """
    n, m = _shape(shape)
    ln = 4.0 * np.sin(np.pi * np.arange(n) / (2 * n)) ** 2
    lm = 4.0 * np.sin(np.pi * np.arange(m) / (2 * m)) ** 2
    return ln[:, None] + lm[None, :]


def lam_max(shape) -> float:
    """Largest Laplacian eigenvalue of the grid (< 8; < 4 on a chain)."""
    n, m = _shape(shape)
    return float(4.0 * math.sin(math.pi * (n - 1) / (2 * n)) ** 2
                 + 4.0 * math.sin(math.pi * (m - 1) / (2 * m)) ** 2)


def laplacian(shape) -> np.ndarray:
    """The explicit (N, N) Laplacian, N = n m, row-major (index j m + i).
    For checks on small grids only."""
    n, m = _shape(shape)
    N = n * m
    if N > 4096:
        raise ValueError(f"laplacian of {n} x {m} = {N} masses is too big to build densely "
                         f"(at most 4096); use eigenvalues() for the spectrum")
    L = np.zeros((N, N))
    for j in range(n):
        for i in range(m):
            a = j * m + i
            for jj, ii in ((j - 1, i), (j + 1, i), (j, i - 1), (j, i + 1)):
                if 0 <= jj < n and 0 <= ii < m:
                    b = jj * m + ii
                    L[a, a] += 1.0
                    L[a, b] -= 1.0
    return L


def basis(n: int) -> np.ndarray:
    """Orthonormal eigenvectors of the free chain of n masses, as rows:
    ``C[p, j] = sqrt((2 - δ_p0)/n) cos(π p (j + 1/2) / n)`` (the DCT-II)."""
    n = v.positive_int("n", n)
    p = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    c = np.cos(np.pi * p * (j + 0.5) / n) * math.sqrt(2.0 / n)
    c[0] /= math.sqrt(2.0)
    return c


def mode_shape(shape, p: int, q: int) -> np.ndarray:
    """Unit-norm mode (p, q) as an (n, m) field (chain: p = 0)."""
    n, m = _shape(shape)
    if not (0 <= p < n and 0 <= q < m):
        raise ValueError(f"mode ({p}, {q}) is invalid for a {n} x {m} grid: "
                         f"valid p in [0, {n - 1}], q in [0, {m - 1}]")
    return np.outer(basis(n)[p], basis(m)[q])


def project(field) -> np.ndarray:
    """Modal amplitudes ``A[p, q]`` of an (n, m) field: ``X = Σ A_pq φ_pq``."""
    X = np.asarray(field, float)
    if X.ndim == 1:
        X = X[None, :]
    n, m = X.shape
    return basis(n) @ X @ basis(m).T


def reconstruct(amplitudes) -> np.ndarray:
    """Inverse of :func:`project`."""
    A = np.asarray(amplitudes, float)
    n, m = A.shape
    return basis(n).T @ A @ basis(m)


# -- one mode as a damped oscillator --------------------------------------

def _params(params):
    for f in _PARAM_FIELDS:
        if not hasattr(params, f):
            raise ValueError(f"params must have fields {', '.join(_PARAM_FIELDS)} "
                             f"(a RefinementParams), got {type(params).__name__}")
    return params


def stable_dt_mode(k: float, z_explicit: float, z_implicit: float, mass: float) -> float:
    """Exact stability bound [s] of one mode under the surface's scheme.

    Symplectic Euler with the explicit viscosity ``z_explicit`` and the
    implicit ``z_implicit`` [N s/m]: with ``ω² = k/m`` and ``δ = (z_e - z_i)/m``
    the characteristic polynomial of one step,
    ``(1 + h z_i/m) μ² - (2 + h (z_i - z_e)/m - h² ω²) μ + (1 - h z_e/m)``,
    has both roots inside the unit circle iff ``ω² h² + 2 δ h < 4`` (Jury).
    """
    w2 = k / mass
    d = (z_explicit - z_implicit) / mass
    if w2 <= 0.0:
        return 2.0 / d if d > 0.0 else math.inf
    return (-d + math.sqrt(d * d + 4.0 * w2)) / w2


def _critical_mass_mode(k: float, z_e: float, z_i: float, dt: float | None) -> float:
    """Mass that makes one mode (k, z_e explicit + z_i implicit) critical.

    Continuous time (dt None): ``m = (z_e + z_i)² / 4k``. Sampled at ``dt``
    with the surface's scheme: the characteristic polynomial of
    :func:`stable_dt_mode` has a double root iff
    ``m = ((z_e + k dt - z_i)² + 4 z_i z_e) / 4k``, which tends to the
    continuous value as dt -> 0. The double root ``μ`` must be positive (a
    non-oscillating decay); else the sampled system cannot be critical at
    that rate and ValueError is raised.
    """
    if k <= 0.0:
        raise ValueError("critical mass: the mode's stiffness k_g + λ k_p must be > 0")
    if z_e + z_i <= 0.0:
        raise ValueError("critical mass: the mode's viscosity z_g + λ z_p must be > 0")
    if dt is None:
        return (z_e + z_i) ** 2 / (4.0 * k)
    h = v.positive("dt", dt, "s")
    m = ((z_e + k * h - z_i) ** 2 + 4.0 * z_i * z_e) / (4.0 * k)
    u = h / m
    mu = (2.0 + (z_i - z_e - k * h) * u) / (2.0 * (1.0 + z_i * u))
    if mu <= 0.0:
        raise ValueError(
            f"no mass makes this mode critical at dt = {h:.4g} s: k dt = {k * h:.4g} N s/m exceeds "
            f"its viscosity {z_e + z_i:.4g} N s/m, so the double root of the sampled "
            f"oscillator is negative (a Nyquist oscillation); lower dt or use dt=None")
    return m


def critical_mass(params, shape=PAPER_SHAPE, dt: float | None = None) -> float:
    """Mass [kg] that makes the highest mode (λ_max of ``shape``) critically
    damped: in continuous time (``dt=None``, ``ζ_max = 1``), or as integrated
    at the sample step ``dt`` [s] (double root of the sampled oscillator).

    The paper gives no mass; its rule (§7.2c) is that the high-order modes be
    critically damped. For its set on 175 x 175 masses (λ_max = 7.99936),
    ``k = 24.0 N/m`` and ``z = 0.41 N s/m``: 1.751 g in continuous time, and
    3.317 g when run as the paper ran it, one step per sample at 150 Hz.
    """
    p = _params(params)
    lm = lam_max(shape)
    return _critical_mass_mode(p.k_g + lm * p.k_p, lm * p.z_p, p.z_g, dt)


def discrete_zeta(k, z_e, z_i, mass, dt):
    """Damping ratio a mode really has when integrated at step ``dt`` [s]:
    the roots μ of one step map to ``s = ln μ / dt`` and ``ζ = -Re(s1+s2) /
    (2 sqrt|s1 s2|)`` (1 at a double root; a negative real root, a Nyquist
    oscillation, is mapped with the principal log). NaN where unstable."""
    k = np.asarray(k, float); ze = np.asarray(z_e, float)
    zi = np.broadcast_to(np.asarray(z_i, float), k.shape)
    u = dt / mass
    a = 1.0 + zi * u
    b = -(2.0 + (zi - ze) * u - k * dt * u)
    c = 1.0 - ze * u
    disc = (b * b - 4 * a * c).astype(complex)
    sq = np.sqrt(disc)
    mu1 = (-b + sq) / (2 * a)
    mu2 = (-b - sq) / (2 * a)
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = np.log(mu1.astype(complex)) / dt
        s2 = np.log(mu2.astype(complex)) / dt
        zeta = -(s1 + s2).real / (2.0 * np.sqrt(np.abs(s1 * s2)))
    unstable = (np.abs(mu1) >= 1.0) | (np.abs(mu2) >= 1.0)
    zeta = np.where(unstable, np.nan, zeta)
    return np.where(k > 0, zeta, np.inf)               # a free mode (k = 0) never oscillates


# -- the analysis ---------------------------------------------------------

class ModalAnalysis:
    """Every mode of an (n, m) surface: arrays of shape (n, m) indexed by
    (p, q). ``lam`` λ; ``k`` [N/m], ``z`` [N s/m]; ``zeta`` (continuous);
    ``omega_n`` sqrt(k/m) [rad/s]; ``freq`` damped frequency [Hz] (0 when
    over-damped); ``tau_fast``, ``tau_slow`` the time constants [s] of the two
    roots (equal, ``2m/z``, when under-damped; ``tau_slow`` inf for a free
    mode with k = 0)."""

    def __init__(self, shape, params, mass: float):
        p = _params(params)
        self.shape = _shape(shape)
        self.params = p
        self.mass = v.positive("mass", mass, "kg")
        self.lam = eigenvalues(self.shape)
        self.k = p.k_g + self.lam * p.k_p
        self.z = p.z_g + self.lam * p.z_p
        m = self.mass
        with np.errstate(divide="ignore", invalid="ignore"):
            self.zeta = np.where(self.k > 0, self.z / (2.0 * np.sqrt(self.k * m)), np.inf)
        self.omega_n = np.sqrt(self.k / m)
        sig = self.z / (2.0 * m)
        w2 = self.k / m
        dd = sig * sig - w2
        self.freq = np.where(dd < 0, np.sqrt(np.maximum(-dd, 0.0)) / (2 * np.pi), 0.0)
        root = np.sqrt(np.maximum(dd, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            fast = np.where(dd < 0, 1.0 / sig, 1.0 / (sig + root))
            # slow root sig - sqrt(sig² - w²), written without cancellation
            slow_rate = np.where(dd < 0, sig, w2 / (sig + root))
            self.tau_fast = np.where(sig > 0, fast, np.inf)
            self.tau_slow = np.where(slow_rate > 0, 1.0 / slow_rate, np.inf)

    @property
    def lam_max(self) -> float:
        return float(self.lam.max())

    def stable_dt(self) -> float:
        """Exact stability bound [s] of the surface without contacts (the
        highest mode's, :func:`stable_dt_mode`)."""
        p = self.params
        lm = self.lam_max
        return stable_dt_mode(p.k_g + lm * p.k_p, lm * p.z_p, p.z_g, self.mass)

    def discrete_zeta(self, dt: float) -> np.ndarray:
        p = self.params
        return discrete_zeta(self.k, self.lam * p.z_p, p.z_g, self.mass, dt)

    def pick(self, count: int = 8) -> list:
        """(p, q) of ``count`` modes spread over the spectrum: the lowest
        non-zero, log-spaced ones, and the highest."""
        lam = self.lam
        flat = np.sort(np.unique(np.round(lam[lam > 0], 12)))
        if flat.size == 0:
            return [(0, 0)]
        targets = np.geomspace(flat[0], flat[-1], max(count - 1, 2))
        out = [(0, 0)]
        for t in targets:
            idx = np.unravel_index(np.argmin(np.abs(lam - t)), lam.shape)
            idx = (int(idx[0]), int(idx[1]))
            if idx not in out:
                out.append(idx)
        return out

    def table(self, count: int = 8, dt: float | None = None) -> str:
        hdr = f"{'p':>4} {'q':>4} {'lambda':>10} {'k [N/m]':>10} {'z [Ns/m]':>10} " \
              f"{'zeta':>8} {'f_d [Hz]':>9} {'tau_fast[s]':>11} {'tau_slow[s]':>11}"
        if dt is not None:
            hdr += f" {'zeta@h':>8}"
            zd = self.discrete_zeta(dt)
        lines = [hdr]
        for (p, q) in self.pick(count):
            s = (f"{p:4d} {q:4d} {self.lam[p, q]:10.4g} {self.k[p, q]:10.4g} {self.z[p, q]:10.4g} "
                 f"{self.zeta[p, q]:8.3g} {self.freq[p, q]:9.3g} {self.tau_fast[p, q]:11.4g} "
                 f"{self.tau_slow[p, q]:11.4g}")
            if dt is not None:
                s += f" {zd[p, q]:8.3g}"
            lines.append(s)
        return "\n".join(lines)


def analyse(shape, params, mass: float) -> ModalAnalysis:
    """The modal analysis of an (n, m) surface (or a chain of n masses)."""
    return ModalAnalysis(shape, params, mass)


def plot_modes(shape, params, mass: float, path, dt: float | None = None) -> str:
    """PNG of ζ against λ (continuous, and as integrated at ``dt``) and of
    the modes' time constants and periods. Returns the path written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = analyse(shape, params, mass)
    p = a.params
    lam = np.unique(np.round(a.lam[a.lam > 0], 12))
    if lam.size > 4000:
        lam = lam[np.unique(np.geomspace(1, lam.size, 4000).astype(int) - 1)]
    lc = np.geomspace(lam[0], lam[-1], 400) if lam.size else np.array([1e-3, 8.0])
    k = p.k_g + lc * p.k_p
    z = p.z_g + lc * p.z_p
    m = a.mass
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = z / (2 * np.sqrt(k * m))
    sig = z / (2 * m)
    dd = sig ** 2 - k / m
    root = np.sqrt(np.maximum(dd, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        tf = np.where(dd < 0, 1 / sig, 1 / (sig + root))
        ts = np.where(dd < 0, 1 / sig, (sig + root) / (k / m))
        period = np.where(dd < 0, 2 * np.pi / np.sqrt(np.maximum(-dd, 1e-300)), np.nan)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    lk = p.k_g + lam * p.k_p
    lz = p.z_g + lam * p.z_p
    with np.errstate(divide="ignore", invalid="ignore"):
        ax[0].semilogx(lam, lz / (2 * np.sqrt(lk * m)), ".", ms=2, color="0.6", label="modes")
    ax[0].semilogx(lc, zeta, "-", color="C0", label="ζ (continuous)")
    if dt is not None:
        ax[0].semilogx(lc, discrete_zeta(k, lc * p.z_p, p.z_g, m, dt), "--", color="C1",
                       label=f"ζ as integrated, h = {dt * 1e3:.3g} ms")
    ax[0].axhline(1.0, color="k", lw=0.8, ls=":")
    ax[0].set_xlabel("λ (Laplacian eigenvalue)")
    ax[0].set_ylabel("damping ratio ζ")
    ax[0].set_yscale("log")
    ax[0].set_title("critical = 1: over-damped above, oscillating below")
    ax[0].legend(fontsize=8)
    ax[1].loglog(lc, tf, label="τ fast")
    ax[1].loglog(lc, ts, label="τ slow")
    ax[1].loglog(lc, period, ":", label="period (if oscillating)")
    if dt is not None:
        ax[1].axhline(dt, color="k", lw=0.8, ls=":", label="dt")
    ax[1].set_xlabel("λ")
    ax[1].set_ylabel("[s]")
    ax[1].set_title("time constants of each mode")
    ax[1].legend(fontsize=8)
    n, mm = a.shape
    fig.suptitle(f"refinement modes, {n} x {mm} masses, m = {m * 1e3:.4g} g, "
                 f"k_g={p.k_g:g} z_g={p.z_g:g} k_p={p.k_p:g} z_p={p.z_p:g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


# -- choosing parameters --------------------------------------------------

def propose(m_mass: float, dt: float, shape=PAPER_SHAPE, *, k_g: float = 0.0,
            lam_over: float | None = None, margin: float = 0.8,
            k_c: float = 1.0, z_c: float = 0.01, r_c: float = 0.01):
    """Propose ``(k_p, z_p, k_g, z_g)`` for mass ``m_mass`` [kg] sampled at
    ``dt`` [s], as a :class:`mjsoil.refinement.RefinementParams` (``k_c, z_c,
    r_c`` are passed through).

    The paper's rule (§7.2c): the marking excites all modes; the fresh
    trace's sharp edges are the high-order modes, which must die out
    quickly and without ringing (critically damped), while the low-order
    modes, the trace's global shape, must creep and keep it (over-damped).
    By Eq. (4) with ``c(λ) = 2 sqrt(m (k_g + λ k_p))`` the critical viscosity
    of mode λ, mode λ is over-damped iff ``z_g + λ z_p >= c(λ)``.

    - ``k_g`` low (default 0): then ``c(0) = 0`` and the lowest modes are
      over-damped by any ``z_g > 0``; their slow time constant
      ``(z_g + λ z_p)/(λ k_p)`` grows without bound as λ -> 0, so the global
      shape of a trace persists.
    - ``k_p`` high: the highest one the explicit scheme affords at ``dt``
      with the safety ``margin`` (fraction of the stability bound, contacts
      ``k_c, z_c`` included), so that propagation is fast and the
      time constants of the high modes are short.
    - ``z_p, z_g``: ``c`` is concave in λ, so the line ``z_g + λ z_p``
      through ``c`` at λ_max and at ``lam_over`` lies above ``c`` for
      λ <= lam_over (over-damped) and below it between (oscillating). The
      default ``lam_over = λ_max`` takes the tangent at λ_max: the highest
      mode exactly critical and every other mode over-damped (it gives
      ``z_g = λ_max z_p`` when ``k_g = 0``). A smaller ``lam_over`` gives the
      paper's flavour, a light viscous environment ``z_g`` and a band of
      lightly oscillating middle modes. The paper's own set, with the
      default 3.317 g mass, has the top mode critical as sampled at 150 Hz
      (ζ = 0.73 in continuous time), the modes below λ ≈ 0.0025 over-damped
      (8 of 30 625) and the least damped mode ζ = 0.22 at λ = z_g/z_p = 0.2
      (see :func:`analyse`).

    Raises ValueError if no ``k_p > 0`` is stable at ``dt`` (e.g. a contact
    too stiff for that step: add substeps, or lower ``k_c``).
    """
    from .refinement import RefinementParams, stable_dt as surface_stable_dt

    m = v.positive("m_mass", m_mass, "kg")
    h = v.positive("dt", dt, "s")
    k_g = v.nonnegative("k_g", k_g, "N/m")
    margin = v.in_range("margin", margin, 0.0, 1.0, lo_open=True)
    lm = lam_max(shape)
    if lam_over is None:
        lam_over = lm
    lam_over = v.in_range("lam_over", lam_over, 0.0, lm, lo_open=True)

    def build(k_p):
        c = lambda lam: 2.0 * math.sqrt(m * (k_g + lam * k_p))
        if lam_over >= lm * (1 - 1e-12):
            z_p = k_p * math.sqrt(m / (k_g + lm * k_p))           # c'(λ_max)
        else:
            z_p = (c(lm) - c(lam_over)) / (lm - lam_over)
        z_g = c(lm) - lm * z_p
        return RefinementParams(k_g=k_g, z_g=max(z_g, 0.0), k_p=k_p, z_p=z_p,
                                k_c=k_c, z_c=z_c, r_c=r_c)

    def ok(k_p):
        return h <= margin * surface_stable_dt(build(k_p), m, shape)

    lo, hi = 0.0, 1.0
    if not ok(1e-12 * max(m / (h * h), 1.0)):
        raise ValueError(
            f"no k_p > 0 is stable at dt = {h:.4g} s with mass {m:.4g} kg and contacts "
            f"k_c = {k_c:g} N/m, z_c = {z_c:g} N s/m: lower dt or k_c, or raise the mass")
    while ok(hi):
        lo, hi = hi, hi * 4.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return build(lo)


# -- command line ---------------------------------------------------------

def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``mjsoil modes`` on an ``argparse`` subparsers object; the
    parsed namespace's ``func`` runs it and returns the exit code."""
    p = subparsers.add_parser("modes", help="modal analysis of a refinement surface (paper §7.2c)",
                              description=__doc__.split("\n\n")[0])
    _add_arguments(p)
    p.set_defaults(func=_run)
    return p


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=PAPER_SHAPE[0], help="rows (1 for a chain)")
    p.add_argument("--m", type=int, default=PAPER_SHAPE[1], help="columns")
    p.add_argument("--kp", type=float, default=3.0, help="neighbour stiffness k_p [N/m]")
    p.add_argument("--zp", type=float, default=0.05, help="neighbour viscosity z_p [N s/m]")
    p.add_argument("--kg", type=float, default=0.0, help="ground stiffness k_g [N/m]")
    p.add_argument("--zg", type=float, default=0.01, help="ground viscosity z_g [N s/m]")
    p.add_argument("--kc", type=float, default=1.0, help="contact stiffness k_c [N/m]")
    p.add_argument("--zc", type=float, default=0.01, help="contact viscosity z_c [N s/m]")
    p.add_argument("--mass", type=float, default=None,
                   help="mass of each refinement mass [kg] (default: the highest mode "
                        "critically damped as run at --rate)")
    p.add_argument("--rate", type=float, default=PAPER_RATE, help="sampling rate [Hz]")
    p.add_argument("--rows", type=int, default=8, help="modes to list")
    p.add_argument("--out", default=None, help="write the plot to this PNG")


def _run(args) -> int:
    from .refinement import RefinementParams, default_mass, stable_dt as surface_stable_dt
    try:
        params = RefinementParams(k_g=args.kg, z_g=args.zg, k_p=args.kp, z_p=args.zp,
                                  k_c=args.kc, z_c=args.zc)
        shape = _shape((args.n, args.m))
        dt = 1.0 / v.positive("rate", args.rate, "Hz")
        mass = default_mass(params, shape) if args.mass is None else args.mass
        a = analyse(shape, params, mass)
    except ValueError as e:
        print(f"mjsoil modes: {e}", file=sys.stderr)
        return 2
    n, m = shape
    bound = surface_stable_dt(params, mass, shape)
    nsub = max(1, math.ceil(dt / (0.9 * bound) - 1e-12))
    h = dt / nsub
    print(f"refinement surface {n} x {m} masses, m = {mass:.6g} kg; "
          f"k_g={params.k_g:g} z_g={params.z_g:g} k_p={params.k_p:g} z_p={params.z_p:g} "
          f"(N/m, N s/m); lambda in [0, {a.lam_max:.6g}]")
    print(f"zeta: continuous; zeta@h: as integrated with substep h = {h * 1e3:.4g} ms")
    print(a.table(args.rows, dt=h))
    over = a.zeta >= 1.0
    print(f"over-damped or critical modes: {int(over.sum())} of {n * m}; "
          f"highest mode zeta = {a.zeta.flat[np.argmax(a.lam)]:.4g} "
          f"(as integrated: {a.discrete_zeta(h).flat[np.argmax(a.lam)]:.4g})")
    print(f"stability bound without contacts {a.stable_dt() * 1e3:.4g} ms, with contacts "
          f"above and below {bound * 1e3:.4g} ms; substeps at {args.rate:g} Hz: {nsub}")
    if args.out:
        print(f"wrote {plot_modes(shape, params, mass, args.out, dt=h)}")
    return 0


def main(argv=None) -> int:
    """``mjsoil modes --n 175 --m 175 --kp 3 --zp 0.05 --kg 0 --zg 0.01
    --mass ... --out modes.png``: print a table of modes, write the plot."""
    p = argparse.ArgumentParser(prog="mjsoil modes",
                                description="modal analysis of a refinement surface (paper §7.2c)")
    _add_arguments(p)
    return _run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
