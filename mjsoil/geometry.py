"""Point-vs-primitive geometry in MuJoCo conventions, as numba kernels.

Geom type codes are MuJoCo's ``mjtGeom``; sizes follow ``model.geom_size``:

- SPHERE    (r, -, -)
- CAPSULE   (r, half-length of the core segment along local z, -)
- ELLIPSOID (rx, ry, rz)
- CYLINDER  (r, half-height along local z, -)
- BOX       (half-sizes hx, hy, hz)

A pose is ``data.geom_xpos[g]`` (3,) and ``data.geom_xmat[g]`` (9,), the
row-major rotation with world = R @ local.

Signed distances are negative inside, and normals point outward (the
gradient of the distance field). Sphere, capsule, cylinder and box are exact.
The ellipsoid uses Inigo Quilez's scaled-sphere estimate

    d = k0 (k0 - 1) / k1,   k0 = |p / r|,  k1 = |p / r^2|,

with the normalised gradient of that estimate as the normal. Its sign is
exact (d < 0 iff p is inside), d = 0 exactly on the surface (to rounding),
and d is exact outside on the three principal axes. Elsewhere it is
first-order accurate at the surface, |d_est - d| <= C d^2 / r_min, with C
growing with the aspect ratio: measured against the exact distance
(tests/test_geometry.py), C ~ 0.4 and a relative error under 4 % in the
shell |d| < 0.1 r_min for semi-axes (0.3, 0.5, 0.8); C ~ 2 and 16 % for
(0.1, 0.5, 1.0); a near-sphere (0.5, 0.4, 0.45) is within 0.3 %. Deep
inside it can overstate the depth by up to r_max - r_min; at the centre it
returns the exact -r_min.

Degenerate points never give NaN: at a sphere's centre the normal is +z, on
a capsule's or cylinder's axis the radial direction is +x, and ties between
box faces (or cylinder side and cap, or equal ellipsoid axes) prefer z,
then y. The hot kernels allocate nothing and return tuples of floats.
"""
from __future__ import annotations

import math

import numpy as np

from mjsoil._numba import njit

SPHERE = 2
CAPSULE = 3
ELLIPSOID = 4
CYLINDER = 5
BOX = 6

INF = math.inf


@njit(forceinline=True)
def _sgn(x):
    return 1.0 if x >= 0.0 else -1.0


@njit(forceinline=True)
def sdf_local(gtype, s0, s1, s2, px, py, pz):
    """Signed distance and outward unit normal of local point p: (d, nx, ny, nz)."""
    if gtype == SPHERE:
        n = math.sqrt(px * px + py * py + pz * pz)
        if n == 0.0:
            return -s0, 0.0, 0.0, 1.0
        return n - s0, px / n, py / n, pz / n

    if gtype == CAPSULE:
        # the surface lies r away from the core segment z in [-h, h]
        vz = pz - min(max(pz, -s1), s1)
        n = math.sqrt(px * px + py * py + vz * vz)
        if n == 0.0:
            return -s0, 1.0, 0.0, 0.0
        return n - s0, px / n, py / n, vz / n

    if gtype == CYLINDER:
        rho = math.sqrt(px * px + py * py)     # (not hypot: a slow libm call)
        ux, uy = (px / rho, py / rho) if rho > 0.0 else (1.0, 0.0)
        dr = rho - s0            # beyond the side (> 0) or under it (< 0)
        dz = abs(pz) - s1        # beyond the caps (> 0) or under them (< 0)
        sz = _sgn(pz)
        if dr > 0.0 and dz > 0.0:
            # outside both: the rim circle is nearest
            d = math.sqrt(dr * dr + dz * dz)
            return d, dr * ux / d, dr * uy / d, dz * sz / d
        if dr > 0.0:
            return dr, ux, uy, 0.0
        if dz >= dr:             # beyond a cap, or inside with a cap nearest
            return dz, 0.0, 0.0, sz
        return dr, ux, uy, 0.0

    if gtype == BOX:
        qx = abs(px) - s0
        qy = abs(py) - s1
        qz = abs(pz) - s2
        # outside: Euclidean distance to the nearest face, edge or corner
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        d = math.sqrt(ox * ox + oy * oy + oz * oz)
        if d > 0.0:
            return d, _sgn(px) * ox / d, _sgn(py) * oy / d, _sgn(pz) * oz / d
        # inside (or on the surface): the nearest face is the largest q
        if qz >= qx and qz >= qy:
            return qz, 0.0, 0.0, _sgn(pz)
        if qy >= qx:
            return qy, 0.0, _sgn(py), 0.0
        return qx, _sgn(px), 0.0, 0.0

    if gtype == ELLIPSOID:
        m = max(abs(px), abs(py), abs(pz))
        if m == 0.0:
            # centre: the nearest surface point ends the shortest semi-axis
            if s2 <= s0 and s2 <= s1:
                return -s2, 0.0, 0.0, 1.0
            if s1 <= s0:
                return -s1, 0.0, 1.0, 0.0
            return -s0, 1.0, 0.0, 0.0
        # work with q = p / m so that no square underflows; k0 = m a, k1 = m b
        ax, ay, az = px / m / s0, py / m / s1, pz / m / s2
        bx, by, bz = ax / s0, ay / s1, az / s2
        a = math.sqrt(ax * ax + ay * ay + az * az)
        b = math.sqrt(bx * bx + by * by + bz * bz)
        k0 = m * a
        d = a * (k0 - 1.0) / b
        # grad d, times the positive factor k0 k1^3 / m^3
        c1 = (2.0 * k0 - 1.0) * b * b
        c2 = a * a * (k0 - 1.0)
        gx = bx * (c1 - c2 / (s0 * s0))
        gy = by * (c1 - c2 / (s1 * s1))
        gz = bz * (c1 - c2 / (s2 * s2))
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        if g == 0.0:             # not reached for p != 0; keep the implicit normal
            gx, gy, gz, g = bx, by, bz, b
        return d, gx / g, gy / g, gz / g

    raise ValueError("geometry: unsupported geom type")


@njit
def sdf_world(gtype, size, pos, mat, px, py, pz):
    """sdf_local of world point p for a geom at (pos, mat); normal in world."""
    dx, dy, dz = px - pos[0], py - pos[1], pz - pos[2]
    # local = R^T (p - pos)
    lx = mat[0] * dx + mat[3] * dy + mat[6] * dz
    ly = mat[1] * dx + mat[4] * dy + mat[7] * dz
    lz = mat[2] * dx + mat[5] * dy + mat[8] * dz
    d, nx, ny, nz = sdf_local(gtype, size[0], size[1], size[2], lx, ly, lz)
    return (d,
            mat[0] * nx + mat[1] * ny + mat[2] * nz,
            mat[3] * nx + mat[4] * ny + mat[5] * nz,
            mat[6] * nx + mat[7] * ny + mat[8] * nz)


@njit
def _quad(a, b, c):
    """Interval of t with a t^2 + 2 b t + c <= 0 for a >= 0; empty is (inf, -inf)."""
    if a == 0.0:                 # the line runs parallel to the quadric's axis
        return (-INF, INF) if c <= 0.0 else (INF, -INF)
    disc = b * b - a * c
    if disc < 0.0:
        return INF, -INF
    q = -(b + _sgn(b) * math.sqrt(disc))   # the root pair without cancellation
    if q == 0.0:                 # b = c = 0: the line grazes at t = 0
        return 0.0, 0.0
    t1, t2 = q / a, c / q
    return min(t1, t2), max(t1, t2)


@njit
def _slab(o, u, h):
    """Interval of t with |o + t u| <= h."""
    if u == 0.0:
        return (-INF, INF) if abs(o) <= h else (INF, -INF)
    t1, t2 = (-h - o) / u, (h - o) / u
    return min(t1, t2), max(t1, t2)


@njit
def bottom_z(gtype, size, pos, mat, x, y):
    """Lowest z where the vertical line through (x, y) meets the solid, else +inf."""
    if not (gtype == SPHERE or gtype == BOX or gtype == ELLIPSOID or gtype == CYLINDER
            or gtype == CAPSULE):
        raise ValueError("geometry: unsupported geom type")
    return vertical_chord(gtype, size[0], size[1], size[2], pos[0], pos[1], pos[2],
                          mat[0], mat[1], mat[2], mat[3], mat[4], mat[5], mat[6], mat[7],
                          mat[8], x, y)[0]


@njit(forceinline=True)
def vertical_chord(gtype, r, h, s2, cx, cy, cz, m0, m1, m2, m3, m4, m5, m6, m7, m8, x, y):
    """The solid's chord on the vertical line through (x, y): its lowest and
    highest z [m], ``(+inf, -inf)`` where the line misses it (or for a type
    :func:`bottom_z` refuses). Size ``r, h, s2``, position ``c``, row-major
    rotation ``m0..m8``, all scalars: for hot loops, which take no array
    views. The five solids are convex: the chord is one interval."""
    dx, dy = x - cx, y - cy
    if gtype == SPHERE:
        rr = r * r - dx * dx - dy * dy
        if rr < 0.0:
            return INF, -INF
        q = math.sqrt(rr)
        return cz - q, cz + q
    # the line in the local frame: o + t u with t = z - pos_z; u = R^T e_z
    ox = m0 * dx + m3 * dy
    oy = m1 * dx + m4 * dy
    oz = m2 * dx + m5 * dy
    ux, uy, uz = m6, m7, m8
    if gtype == BOX:
        lo0, hi0 = _slab(ox, ux, r)
        lo1, hi1 = _slab(oy, uy, h)
        lo2, hi2 = _slab(oz, uz, s2)
        lo, hi = max(lo0, lo1, lo2), min(hi0, hi1, hi2)
    elif gtype == ELLIPSOID:
        # scale to the unit sphere, where the line stays a line
        vx, vy, vz = ux / r, uy / h, uz / s2
        wx, wy, wz = ox / r, oy / h, oz / s2
        lo, hi = _quad(vx * vx + vy * vy + vz * vz, wx * vx + wy * vy + wz * vz,
                       wx * wx + wy * wy + wz * wz - 1.0)
    elif gtype == CYLINDER or gtype == CAPSULE:
        # infinite circular cylinder about local z, cut by the slab |z| <= h
        lo0, hi0 = _quad(ux * ux + uy * uy, ox * ux + oy * uy, ox * ox + oy * oy - r * r)
        lo1, hi1 = _slab(oz, uz, h)
        lo, hi = max(lo0, lo1), min(hi0, hi1)
        if gtype == CAPSULE:
            # union with the two end spheres (a convex union: one interval)
            if lo > hi:
                lo, hi = INF, -INF
            ob = ox * ux + oy * uy
            oo = ox * ox + oy * oy - r * r
            for zc in (h, -h):
                ozc = oz - zc
                lo2, hi2 = _quad(1.0, ob + ozc * uz, oo + ozc * ozc)
                if lo2 <= hi2:
                    lo = min(lo, lo2)
                    hi = max(hi, hi2)
    else:
        return INF, -INF
    if lo <= hi:
        return cz + lo, cz + hi
    return INF, -INF


@njit(forceinline=True)
def _extent(gtype, s0, s1, s2, r0, r1, r2):
    """Half-extent along the world axis whose row of R is (r0, r1, r2)."""
    if gtype == SPHERE:
        return s0
    if gtype == CAPSULE:
        return abs(r2) * s1 + s0
    if gtype == CYLINDER:
        # segment of the axis plus the cap disc seen edge-on
        return abs(r2) * s1 + s0 * math.sqrt(max(0.0, 1.0 - r2 * r2))
    if gtype == BOX:
        return abs(r0) * s0 + abs(r1) * s1 + abs(r2) * s2
    if gtype == ELLIPSOID:
        return math.sqrt((r0 * s0) ** 2 + (r1 * s1) ** 2 + (r2 * s2) ** 2)
    raise ValueError("geometry: unsupported geom type")


@njit
def aabb(gtype, size, pos, mat):
    """World bounding box (xmin, xmax, ymin, ymax, zmin, zmax), exact for all five."""
    s0, s1, s2 = size[0], size[1], size[2]
    ex = _extent(gtype, s0, s1, s2, mat[0], mat[1], mat[2])
    ey = _extent(gtype, s0, s1, s2, mat[3], mat[4], mat[5])
    ez = _extent(gtype, s0, s1, s2, mat[6], mat[7], mat[8])
    return pos[0] - ex, pos[0] + ex, pos[1] - ey, pos[1] + ey, pos[2] - ez, pos[2] + ez


@njit
def _sdf_points(gtype, size, pos, mat, points, d, normals):
    for k in range(points.shape[0]):
        dk, nx, ny, nz = sdf_world(gtype, size, pos, mat,
                                   points[k, 0], points[k, 1], points[k, 2])
        d[k] = dk
        normals[k, 0] = nx
        normals[k, 1] = ny
        normals[k, 2] = nz


def sdf_points(gtype, size, pos, mat, points):
    """sdf_world for many points: returns d (N,) and normals (N, 3). Not hot."""
    size = np.ascontiguousarray(size, dtype=np.float64).reshape(3)
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(3)
    mat = np.ascontiguousarray(mat, dtype=np.float64).reshape(9)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    if int(gtype) not in (SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX):
        raise ValueError(f"gtype = {gtype!r} is invalid: valid values are "
                         f"{SPHERE}, {CAPSULE}, {ELLIPSOID}, {CYLINDER}, {BOX}")
    d = np.empty(points.shape[0])
    normals = np.empty((points.shape[0], 3))
    _sdf_points(int(gtype), size, pos, mat, points, d, normals)
    return d, normals
