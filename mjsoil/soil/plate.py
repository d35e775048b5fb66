"""Simulated bevameter: plate sinkage and shear tests on a carpet.

These are the calibration checks of DESIGN §2.6: a rigid flat plate pushed
into the soil at a slow constant speed gives the pressure–sinkage curve; a
plate under a normal load dragged sideways gives the shear curve.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from .carpet import Carpet

#: plate contact stiffness per area, as a multiple of the soil's k_vert
PLATE_STIFFNESS_RATIO = 100.0


@dataclass(frozen=True)
class PlateCurve:
    """Plate test result: sinkage ``z`` [m] and pressure ``p`` [Pa]."""
    b: float
    shape: str
    z: np.ndarray
    p: np.ndarray
    cell: float
    dims: int


def footprint(carpet: Carpet, shape: str, b: float) -> tuple[np.ndarray, float]:
    """Cell area [m²] under a plate centred at the origin (a cell is under
    the plate when its node is), and the plate's nominal area [m²].
    ``strip``: width ``b`` across x, spanning all of y; ``disc``: radius ``b``."""
    m = carpet.model
    xx, yy = np.meshgrid(m.x, m.y)
    if shape == "strip":
        inside = np.abs(xx) <= b / 2
        return inside * m.cell_area, b * m.dy * m.ny
    if shape == "disc":
        if m.dims != 3:
            raise ValueError("shape 'disc' needs a 3D carpet (dims=3)")
        return (xx ** 2 + yy ** 2 <= b * b) * m.cell_area, math.pi * b * b
    raise ValueError(f"unknown plate shape {shape!r}; valid: strip, disc")


def plate_test(params, b: float, *, shape: str = "disc", dims: int = 3, cell: float = 0.01,
               z_max: float = 0.05, speed: float = 0.01, margin: float | None = None,
               samples: int = 40, layers: int = 1) -> PlateCurve:
    """Push a plate of size ``b`` [m] (disc radius, or strip width) into a
    fresh carpet at ``speed`` [m/s] down to ``z_max`` [m] and record the
    pressure [Pa] at ``samples`` sinkages. The strip test is plane strain:
    in 3D the strip spans the grid along y; in 2D it spans the chain's width.
    """
    b = v.positive("b", b, "m"); cell = v.positive("cell", cell, "m")
    z_max = v.positive("z_max", z_max, "m"); speed = v.positive("speed", speed, "m/s")
    if margin is None:
        margin = max(0.15, 0.75 * b)
    if shape not in ("disc", "strip"):
        raise ValueError(f"unknown plate shape {shape!r}; valid: strip, disc")
    # nodes on cell centres for a strip (its edges fall between nodes), on
    # the centre for a disc
    half = (b if shape == "disc" else b / 2) + margin
    half = (math.ceil(half / cell) + (0.5 if shape == "strip" else 0.0)) * cell
    if dims == 3:
        hy = half if shape == "disc" else 2 * cell
        extent = (-half, half, -hy, hy)
    else:
        extent = (-half, half)
    soil = Carpet(params, extent=extent, cell=cell, dims=dims, width=4 * cell, layers=layers)
    p = soil.model.params
    w, area = footprint(soil, shape, b)
    # a rigid plate: a stiff, critically damped, implicit contact on the cells it covers
    ct = soil.contact
    k_area = PLATE_STIFFNESS_RATIO * p.k_vert
    ct["n"][2] = -1.0
    ct["k"][:] = k_area * w
    ct["c"][:] = 2.0 * np.sqrt(k_area * p.areal_density) * w
    ct["vn"][:] = speed
    dt = soil.dt_stable * 0.9
    n_steps = int(math.ceil(z_max / speed / dt))
    dt = z_max / speed / n_steps
    top = soil.model.rest_z[-1]
    sample_at = np.linspace(0, n_steps, samples + 1).astype(int)[1:]
    zs, ps = [], []
    k = 0
    acc = 0.0
    zacc = 0.0
    count = 0
    for step in range(n_steps):
        zp = -speed * dt * step
        ct["pen"][:] = top + soil.state.u[2, -1] - zp
        soil._substep(dt)
        # the load is averaged over each sampling window, as a load cell would
        acc += ct["f"].sum()
        zacc += speed * dt * (step + 1)
        count += 1
        if k < samples and step + 1 == sample_at[k]:
            zs.append(zacc / count); ps.append(acc / count / area); k += 1
            acc = 0.0; zacc = 0.0; count = 0
    return PlateCurve(b=b, shape=shape, z=np.array(zs), p=np.array(ps), cell=cell, dims=dims)


@dataclass(frozen=True)
class ShearCurve:
    """Shear test: displacement ``j`` [m] and shear stress ``tau`` [Pa] under
    the normal stress ``sigma`` [Pa] on the shear plane (applied pressure plus
    the moving layer's weight)."""
    sigma: float
    j: np.ndarray
    tau: np.ndarray


def shear_test(params, pressure: float, *, size: float = 0.2, cell: float = 0.02,
               travel: float = 0.1, speed: float = 0.05, samples: int = 50) -> ShearCurve:
    """A shear box: a square of soil of side ``size`` [m] (the whole carpet,
    so no unsheared soil holds its edges) under ``pressure`` [Pa] is dragged
    along x at ``speed`` [m/s] for ``travel`` [m] through stiff springs
    attached to the material (displacement control). The material's
    displacement is the masses' elastic displacement plus the plastic slip
    that flowed past them. Returns the shear stress–displacement curve,
    ``samples`` points (each the mean over its stretch of the travel)."""
    pressure = v.nonnegative("pressure", pressure, "Pa")
    size = v.positive("size", size, "m")
    soil = Carpet(params, extent=(-size / 2, size / 2, -size / 2, size / 2), cell=cell)
    m = soil.model
    p = m.params
    area = m.nx * m.ny * m.cell_area
    k_pull = 50 * p.k_horiz * m.cell_area
    dt = m.stable_dt(50 * p.k_horiz) * 0.9
    soil.f_ext[2][:] = -pressure * m.cell_area
    for _ in range(int(0.3 / dt)):           # settle under the normal load
        soil._substep(dt)
    s = soil.state
    n_steps = int(math.ceil(travel / speed / dt))
    js, taus = [], []
    x_start = s.u[0, -1] + s.slip[-1]
    every = max(1, n_steps // v.positive_int("samples", samples, 2))
    acc = 0.0
    jacc = 0.0
    for k in range(1, n_steps + 1):
        target = x_start + speed * dt * k
        f = k_pull * (target - (s.u[0, -1] + s.slip[-1]))
        soil.f_ext[0][:] = f
        soil._substep(dt)
        # averaged over each sampling window, as a load cell would
        acc += f.sum() / area
        jacc += speed * dt * k
        if k % every == 0:
            js.append(jacc / every)
            taus.append(acc / every)
            acc = jacc = 0.0
    sigma = pressure + p.areal_density * m.gravity
    return ShearCurve(sigma=sigma, j=np.array(js), tau=np.array(taus))
