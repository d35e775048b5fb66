"""Point-vs-primitive geometry kernels against independent NumPy references
and against MuJoCo's own ray caster."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjsoil import geometry as G

# size rows as in model.geom_size (unused entries zero)
SIZES = {
    G.SPHERE: (0.4, 0.0, 0.0),
    G.CAPSULE: (0.25, 0.4, 0.0),
    G.ELLIPSOID: (0.3, 0.5, 0.8),
    G.CYLINDER: (0.35, 0.2, 0.0),
    G.BOX: (0.3, 0.5, 0.2),
}
TYPES = list(SIZES)
EXACT = [G.SPHERE, G.CAPSULE, G.CYLINDER, G.BOX]
NAMES = {G.SPHERE: "sphere", G.CAPSULE: "capsule", G.ELLIPSOID: "ellipsoid",
         G.CYLINDER: "cylinder", G.BOX: "box"}


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def poses(seed=0, n=4):
    """Identity (exercises the axis-parallel branches) plus n random poses."""
    rng = np.random.default_rng(seed)
    out = [(np.array([0.1, -0.2, 0.3]), np.eye(3))]
    for _ in range(n):
        out.append((rng.uniform(-1, 1, 3), random_rotation(rng)))
    return out


def args(gtype, pos, R):
    return (np.array(SIZES[gtype], dtype=float), np.asarray(pos, float),
            np.ascontiguousarray(R).ravel())


def to_world(local, pos, R):
    return local @ R.T + pos


def unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def surface_local(gtype, rng, n):
    """Points on the surface, by parametrisation."""
    s0, s1, s2 = SIZES[gtype]
    if gtype == G.SPHERE:
        return s0 * unit(rng, n)
    if gtype == G.ELLIPSOID:
        return np.array([s0, s1, s2]) * unit(rng, n)
    th = rng.uniform(0, 2 * np.pi, n)
    part = rng.integers(0, 3, n)
    if gtype == G.CAPSULE:
        p = np.stack([s0 * np.cos(th), s0 * np.sin(th), rng.uniform(-s1, s1, n)], 1)
        u = unit(rng, n)
        for k, zc in ((1, s1), (2, -s1)):
            m = part == k
            u[m, 2] = np.abs(u[m, 2]) * np.sign(zc)
            p[m] = u[m] * s0 + [0, 0, zc]
        return p
    if gtype == G.CYLINDER:
        p = np.stack([s0 * np.cos(th), s0 * np.sin(th), rng.uniform(-s1, s1, n)], 1)
        rho = s0 * np.sqrt(rng.uniform(0, 1, n))
        cap = part > 0
        p[cap] = np.stack([rho * np.cos(th), rho * np.sin(th),
                           np.where(part == 1, s1, -s1)], 1)[cap]
        return p
    h = np.array([s0, s1, s2])
    p = rng.uniform(-1, 1, (n, 3)) * h
    p[np.arange(n), part] = np.where(rng.uniform(size=n) < 0.5, -1, 1) * h[part]
    return p


def reference_sdf(gtype, p):
    """Obvious closed forms via nearest points (exact types only)."""
    s0, s1, s2 = SIZES[gtype]
    if gtype == G.SPHERE:
        return np.linalg.norm(p, axis=1) - s0
    if gtype == G.CAPSULE:
        c = np.zeros_like(p)
        c[:, 2] = np.clip(p[:, 2], -s1, s1)
        return np.linalg.norm(p - c, axis=1) - s0
    if gtype == G.CYLINDER:
        rho, z = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
        inside = (rho <= s0) & (np.abs(z) <= s1)
        out = np.hypot(rho - np.minimum(rho, s0), z - np.clip(z, -s1, s1))
        return np.where(inside, -np.minimum(s0 - rho, s1 - np.abs(z)), out)
    h = np.array([s0, s1, s2])
    inside = np.all(np.abs(p) <= h, axis=1)
    out = np.linalg.norm(p - np.clip(p, -h, h), axis=1)
    return np.where(inside, -np.min(h - np.abs(p), axis=1), out)


def exact_ellipsoid(p, r):
    """True signed distance by bisection on the closest-point multiplier t
    (Eberly): x_i = r_i^2 p_i / (t + r_i^2) with sum (x_i / r_i)^2 = 1."""
    p = np.abs(p)
    inside = np.sum((p / r) ** 2) < 1
    lo, hi = (-r.min() ** 2, 0.0) if inside else (0.0, r.max() * np.linalg.norm(p))
    for _ in range(200):
        t = 0.5 * (lo + hi)
        if np.sum((r * p / (t + r * r)) ** 2) > 1:
            lo = t
        else:
            hi = t
    d = np.linalg.norm(p - r * r * p / (t + r * r))
    return -d if inside else d


def box_sample(gtype, rng, n, scale=1.6):
    s = np.array(SIZES[gtype])
    ext = {G.SPHERE: [s[0]] * 3, G.CAPSULE: [s[0], s[0], s[0] + s[1]],
           G.CYLINDER: [s[0], s[0], s[1]]}.get(gtype, s)
    return rng.uniform(-scale, scale, (n, 3)) * ext


def test_type_codes_match_mujoco():
    assert G.SPHERE == int(mujoco.mjtGeom.mjGEOM_SPHERE)
    assert G.CAPSULE == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
    assert G.ELLIPSOID == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
    assert G.CYLINDER == int(mujoco.mjtGeom.mjGEOM_CYLINDER)
    assert G.BOX == int(mujoco.mjtGeom.mjGEOM_BOX)


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_surface_points_have_zero_distance(gtype):
    # the ellipsoid estimate is k0 (k0 - 1) / k1 with k0 = 1 up to rounding,
    # so the same 1e-9 holds for it as for the exact types
    rng = np.random.default_rng(1)
    for pos, R in poses(1):
        pts = to_world(surface_local(gtype, rng, 500), pos, R)
        d, n = G.sdf_points(gtype, *args(gtype, pos, R), pts)
        assert np.max(np.abs(d)) < 1e-9
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("gtype", EXACT, ids=NAMES.get)
def test_exact_distance_matches_reference(gtype):
    rng = np.random.default_rng(2)
    for pos, R in poses(2):
        loc = box_sample(gtype, rng, 3000)
        d, _ = G.sdf_points(gtype, *args(gtype, pos, R), to_world(loc, pos, R))
        ref = reference_sdf(gtype, loc)
        assert np.max(np.abs(d - ref)) < 1e-12
        assert (ref < 0).sum() > 200 and (ref > 0).sum() > 200


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_inside_points_are_negative(gtype):
    rng = np.random.default_rng(3)
    s0, s1, s2 = SIZES[gtype]
    for pos, R in poses(3):
        # shrink surface points towards the centre (every primitive is star-shaped)
        loc = surface_local(gtype, rng, 500) * rng.uniform(0.0, 0.999, (500, 1))
        d, _ = G.sdf_points(gtype, *args(gtype, pos, R), to_world(loc, pos, R))
        assert np.all(d < 0)
        if gtype == G.ELLIPSOID:   # sign is exact: compare with the implicit form
            loc = box_sample(gtype, rng, 3000)
            d, _ = G.sdf_points(gtype, *args(gtype, pos, R), to_world(loc, pos, R))
            f = np.sum((loc / np.array(SIZES[gtype])) ** 2, axis=1) - 1
            assert np.array_equal(d < 0, f < 0)


@pytest.mark.parametrize("r, shell, rel_max, c_max", [
    ((0.3, 0.5, 0.8), 0.1, 0.04, 0.5),
    ((0.1, 0.5, 1.0), 0.1, 0.18, 2.2),
    ((0.5, 0.4, 0.45), 0.1, 0.003, 0.05),
])
def test_ellipsoid_accuracy_as_documented(r, shell, rel_max, c_max):
    """|d_est - d| <= C d^2 / r_min near the surface (module docstring)."""
    rng = np.random.default_rng(4)
    r = np.array(r)
    u = unit(rng, 1500)
    on = u / np.sqrt(np.sum((u / r) ** 2, axis=1, keepdims=True))
    nrm = on / r ** 2
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    pts = on + rng.uniform(-shell, shell, (1500, 1)) * r.min() * nrm
    rel, C = [], []
    for p in pts:
        de = exact_ellipsoid(p, r)
        di = G.sdf_local(G.ELLIPSOID, *r, *p)[0]
        rel.append(abs(di - de) / abs(de))
        C.append(abs(di - de) * r.min() / de ** 2)
    assert max(rel) < rel_max and max(C) < c_max


def smooth_points(gtype, loc, d):
    """Keep points away from the surface and from the non-smooth (medial) sets."""
    s0, s1, s2 = SIZES[gtype]
    keep = np.abs(d) > 1e-4
    inside = d < 0
    rho = np.hypot(loc[:, 0], loc[:, 1])
    if gtype == G.SPHERE:
        keep &= np.linalg.norm(loc, axis=1) > 1e-3
    elif gtype == G.CAPSULE:
        keep &= ~inside | (-d < s0 - 1e-3)
    elif gtype == G.CYLINDER:
        keep &= ~inside | ((np.abs((s0 - rho) - (s1 - np.abs(loc[:, 2]))) > 1e-3) & (rho > 1e-3))
    elif gtype == G.BOX:
        gaps = np.sort(np.array([s0, s1, s2]) - np.abs(loc), axis=1)
        keep &= ~inside | (gaps[:, 1] - gaps[:, 0] > 1e-3)
    else:
        keep &= np.linalg.norm(loc, axis=1) > 1e-2
    return keep


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_normal_is_finite_difference_gradient(gtype):
    rng = np.random.default_rng(5)
    eps = 1e-6
    for pos, R in poses(5, n=3):
        a = args(gtype, pos, R)
        loc = box_sample(gtype, rng, 800)
        pts = to_world(loc, pos, R)
        d, n = G.sdf_points(gtype, *a, pts)
        keep = smooth_points(gtype, loc, d)
        assert keep.sum() > 300
        grad = np.empty_like(pts)
        for k in range(3):
            e = np.zeros(3)
            e[k] = eps
            grad[:, k] = (G.sdf_points(gtype, *a, pts + e)[0]
                          - G.sdf_points(gtype, *a, pts - e)[0]) / (2 * eps)
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        if gtype == G.ELLIPSOID:   # the normal is the *normalised* gradient
            grad /= np.linalg.norm(grad, axis=1, keepdims=True)
        assert np.max(np.abs(grad - n)[keep]) < 1e-5


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_degenerate_points_are_finite(gtype):
    s0, s1, s2 = SIZES[gtype]
    special = [(0, 0, 0), (0, 0, 0.05), (0, 0, -s1), (0, 0, s1 + s0), (0, 0, 2.0),
               (s0, 0, 0), (-s0, 0, s1), (s0, s1, s2), (-s0, -s1, -s2), (0, s1, 0),
               (1e-200, 0, 0), (0, -1e-310, 1e-320), (0, 0, 1e-170)]
    for p in special:
        d, nx, ny, nz = G.sdf_local(gtype, s0, s1, s2, *map(float, p))
        assert all(math.isfinite(v) for v in (d, nx, ny, nz)), p
        assert abs(math.sqrt(nx * nx + ny * ny + nz * nz) - 1) < 1e-9, p
    # the centre: deterministic normal, exact depth
    d, *n = G.sdf_local(gtype, s0, s1, s2, 0.0, 0.0, 0.0)
    depth = {G.SPHERE: s0, G.CAPSULE: s0, G.CYLINDER: min(s0, s1),
             G.BOX: min(s0, s1, s2), G.ELLIPSOID: min(s0, s1, s2)}[gtype]
    normal = {G.SPHERE: [0, 0, 1], G.CAPSULE: [1, 0, 0], G.CYLINDER: [0, 0, 1],
              G.BOX: [0, 0, 1], G.ELLIPSOID: [1, 0, 0]}[gtype]
    assert d == -depth and n == normal


def test_unknown_type_raises():
    with pytest.raises(ValueError):
        G.sdf_local(7, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        G.sdf_points(0, np.ones(3), np.zeros(3), np.eye(3).ravel(), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        G.sdf_points(G.BOX, np.ones(3), np.zeros(3), np.eye(3).ravel(), np.zeros(3))


def brute_bottom_z(gtype, a, x, y, step=5e-4, margin=0.01):
    """March up the line with sdf_world, then bisect the first sign change.
    Returns None when the line passes within `margin` of grazing."""
    pos = a[1]
    zs = np.arange(pos[2] - 2.0, pos[2] + 2.0, step)
    d, _ = G.sdf_points(gtype, *a, np.stack([np.full_like(zs, x), np.full_like(zs, y), zs], 1))
    if d.min() > margin:
        return math.inf
    if d.min() > -margin:
        return None
    k = int(np.argmax(d <= 0))
    lo, hi = zs[k - 1], zs[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if G.sdf_world(gtype, *a, x, y, mid)[0] <= 0:
            hi = mid
        else:
            lo = mid
    return hi


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_bottom_z_matches_marching(gtype):
    rng = np.random.default_rng(6)
    hits = misses = 0
    for pos, R in poses(6, n=3):
        a = args(gtype, pos, R)
        x0, x1, y0, y1, _, _ = G.aabb(gtype, *a)
        for _ in range(40):
            x, y = rng.uniform(x0 - 0.1, x1 + 0.1), rng.uniform(y0 - 0.1, y1 + 0.1)
            ref = brute_bottom_z(gtype, a, x, y)
            if ref is None:
                continue
            z = G.bottom_z(gtype, *a, x, y)
            if ref == math.inf:
                misses += 1
                assert z == math.inf
            else:
                hits += 1
                assert abs(z - ref) < 1e-9
    assert hits > 30 and misses > 10


def test_bottom_z_wheel():
    """A wheel: cylinder with its axis along world y, and the same wheel cambered."""
    r, h = 0.3, 0.1
    size, pos = np.array([r, h, 0.0]), np.array([0.5, -0.2, 0.28])
    R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])   # local z -> world -y
    mat = R.ravel()
    for x, y in [(0.5, -0.2), (0.6, -0.15), (0.25, -0.29), (0.79, -0.11)]:
        assert G.bottom_z(G.CYLINDER, size, pos, mat, x, y) == pytest.approx(
            pos[2] - math.sqrt(r * r - (x - pos[0]) ** 2), abs=1e-12)
    for x, y in [(0.81, -0.2), (0.5, -0.31), (0.5, -0.09), (2.0, 2.0)]:
        assert G.bottom_z(G.CYLINDER, size, pos, mat, x, y) == math.inf
    c, s = math.cos(0.2), math.sin(0.2)
    camber = (np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @
              np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ R)
    a = (size, pos, camber.ravel())
    for x, y in [(0.5, -0.2), (0.62, -0.25), (0.35, -0.15), (0.45, -0.33)]:
        assert G.bottom_z(G.CYLINDER, *a, x, y) == pytest.approx(
            brute_bottom_z(G.CYLINDER, a, x, y), abs=1e-9)


def support(gtype, pos, R, w):
    """Farthest surface point in world direction w (independent of aabb)."""
    s = np.array(SIZES[gtype])
    wl = R.T @ w
    if gtype == G.SPHERE:
        p = s[0] * wl
    elif gtype == G.ELLIPSOID:
        p = s * s * wl / np.linalg.norm(s * wl)
    elif gtype == G.BOX:
        p = s * np.where(wl >= 0, 1.0, -1.0)
    else:
        end = np.array([0.0, 0.0, s[1] if wl[2] >= 0 else -s[1]])
        if gtype == G.CAPSULE:
            p = end + s[0] * wl
        else:
            radial = np.array([wl[0], wl[1], 0.0])
            p = end + s[0] * radial / max(np.linalg.norm(radial), 1e-300)
    return R @ p + pos


@pytest.mark.parametrize("gtype", TYPES, ids=NAMES.get)
def test_aabb_is_tight(gtype):
    rng = np.random.default_rng(7)
    for pos, R in poses(7, n=6)[1:]:
        a = args(gtype, pos, R)
        box = np.array(G.aabb(gtype, *a)).reshape(3, 2)
        pts = to_world(surface_local(gtype, rng, 4000), pos, R)
        assert np.all(pts >= box[:, 0] - 1e-12) and np.all(pts <= box[:, 1] + 1e-12)
        for k in range(3):
            for side, sgn in ((1, 1.0), (0, -1.0)):
                w = np.zeros(3)
                w[k] = sgn
                p = support(gtype, pos, R, w)
                assert abs(G.sdf_world(gtype, *a, *p)[0]) < 1e-9
                assert abs(p[k] - box[k, side]) < 1e-9


def test_mujoco_mj_ray_agrees_with_bottom_z():
    rng = np.random.default_rng(8)
    misses = 0
    for gtype in TYPES:
        s = SIZES[gtype]
        nsize = {G.SPHERE: 1, G.CAPSULE: 2, G.CYLINDER: 2}.get(gtype, 3)
        for pos, R in poses(8, n=2):
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).ravel())
            xml = (f'<mujoco><worldbody><geom type="{NAMES[gtype]}" '
                   f'size="{" ".join((f"{v:.17g}" for v in s[:nsize]))}" pos="{" ".join((f"{v:.17g}" for v in pos))}" '
                   f'quat="{" ".join((f"{v:.17g}" for v in quat))}"/></worldbody></mujoco>')
            m = mujoco.MjModel.from_xml_string(xml)
            d = mujoco.MjData(m)
            mujoco.mj_forward(m, d)
            assert m.geom_type[0] == gtype
            size, xpos, xmat = m.geom_size[0], d.geom_xpos[0], d.geom_xmat[0]
            x0, x1, y0, y1, z0, _ = G.aabb(gtype, size, xpos, xmat)
            geomid = np.zeros(1, dtype=np.int32)
            hits = 0
            for _ in range(30):
                x, y = rng.uniform(x0 - 0.05, x1 + 0.05), rng.uniform(y0 - 0.05, y1 + 0.05)
                start = np.array([x, y, z0 - 1.0])
                dist = mujoco.mj_ray(m, d, start, np.array([0.0, 0.0, 1.0]),
                                     None, 1, -1, geomid)
                z = G.bottom_z(gtype, size, xpos, xmat, x, y)
                if dist < 0:
                    misses += 1
                    assert z == math.inf
                else:
                    hits += 1
                    assert z == pytest.approx(start[2] + dist, abs=1e-7)
            assert hits > 5
    assert misses > 20
