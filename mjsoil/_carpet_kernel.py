"""The plastic-carpet time step (paper §5.2), as one numba kernel.

Raw arrays in SI units, written in place. Layout: every node array is
``(nl, ny, nx)`` (layer, row along y, column along x); layer ``nl-1`` is the
surface. Constants come packed in ``c`` (indices ``C_*`` below) so that the
signature stays readable.

One step (symplectic Euler, equivalent to the Störmer–Verlet scheme of
Cordis-Anima, with the anchor viscosities integrated implicitly):

1. neighbour links of a row (x-links, and y-links to the next row):
   vertical elasto-plastic "edge shear" whose threshold hardens with the
   compaction of its two ends (Bekker's ``k_c/b`` term), plus an in-plane
   elasto-plastic cohesion link; forces are exactly opposite on the pair;
2. each node's link to its parent (the fixed anchor for layer 0, the node
   below otherwise): compression along the terrain normal with hardening and
   the substratum as the end of compaction; shear in the tangent plane,
   capped by Mohr–Coulomb ``c + σ tan φ``; plastic shear slip is material
   flowing past the grid point, so the node stays within elastic reach of
   its anchor and the slip lowers the surface by ``dig`` per metre;
3. integrate.

Rows are processed in order with two rolling row buffers, so link forces
never go through memory: the step reads and writes each state array once.
"""
from __future__ import annotations

import math

import numpy as np

from ._numba import njit

# packed constants
C_MASS, C_AREA, C_G, C_KH, C_COHA, C_TANPHI, C_TENSA = 0, 1, 2, 3, 4, 5, 6
C_GX, C_GY, C_CAPX, C_CAPY, C_DX, C_DY = 7, 8, 9, 10, 11, 12
C_KPX, C_KPY, C_HCAPX, C_HCAPY = 13, 14, 15, 16
C_GAMV, C_GAMH, C_DIG, C_N, C_S0, C_EXPO, C_VMAX = 17, 18, 19, 20, 21, 22, 23
N_CONST = 24


@njit(inline="always")
def _hvar(s, n, s0, expo):
    """Hardening variable H(S): S^n (power law) or exp(S/s0)-1 (exponential)."""
    if s <= 0.0:
        return 0.0
    if expo:
        return math.expm1(s / s0)
    return s ** n


@njit(fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})
def carpet_step(h, c, kv_l, kphia_l, preload_l,
                nrm, cap, floor,
                ux, uy, uz, vx, vy, vz, S, H, E, slip, px, py, hx, hy,
                fext, cn, ck, cc, cpen, cvn, fc, bufc, bufn, lf, diag, j0, j1, i0, i1):
    """Advance the carpet by ``h`` seconds. Returns -1 if every velocity
    stayed finite and below ``c[C_VMAX]``, else the flat index of the first
    node that diverged.

    Static: ``kv_l, kphia_l, preload_l`` per layer [N/m, N/m^n, N];
    ``nrm (3, ny, nx)`` rest normals; ``cap (nl, ny, nx)`` compaction capacity
    of each parent link [m] (soil depth share); ``floor (nl, ny, nx)`` the
    lowest displacement ``uz`` [m] a node can have (the substratum).
    State (nl, ny, nx): displacements ``u*`` [m] from rest, velocities ``v*``
    [m/s], plastic compaction ``S`` [m] and its hardening variable ``H``,
    excavation ``E`` [m], accumulated shear slip [m], plastic offsets of the
    vertical (``px``, ``py``) and in-plane (``hx``, ``hy``) neighbour links [m].
    ``fext (3, ny, nx)``: external force on surface nodes [N].
    Contacts of the surface nodes, integrated implicitly (backward Euler on
    the penetration, so that a stiff contact never limits the step):
    ``ck, cc (ny, nx)`` contact stiffness [N/m] and viscosity [N s/m] (0 = no
    contact), ``cn (3, ny, nx)`` unit normal pushing the node out of the body,
    ``cpen`` penetration at the start of the step [m], ``cvn`` the body
    surface's velocity along ``cn`` [m/s]. ``fc (ny, nx)`` receives the
    repulsive force [N] applied along ``cn`` (its opposite acts on the body).
    Work buffers: ``bufc, bufn (5, nl, nx)``, ``lf (2, nx+1)``.
    Only rows ``j0:j1`` and columns ``i0:i1`` are stepped (an active domain;
    the rest sleeps, and the domain's border is a free edge).
    ``diag (3,)`` receives the total force [N] the fixed world (anchors,
    substratum, environment viscosity) exerted on the soil during the step,
    so that momentum can be balanced exactly.
    """
    nl, ny, nx = uz.shape
    m = c[C_MASS]
    inv_m = 1.0 / m
    g = c[C_G]
    kh = c[C_KH]
    coha = c[C_COHA]
    tanphi = c[C_TANPHI]
    tensa = c[C_TENSA]
    gx = c[C_GX]; gy = c[C_GY]
    capx = c[C_CAPX]; capy = c[C_CAPY]
    cdx = c[C_DX]; cdy = c[C_DY]
    kpx = c[C_KPX]; kpy = c[C_KPY]
    hcapx = c[C_HCAPX]; hcapy = c[C_HCAPY]
    dampv = 1.0 / (1.0 + h * c[C_GAMV])
    damph = 1.0 / (1.0 + h * c[C_GAMH])
    dig = c[C_DIG]
    n_exp = c[C_N]; s0 = c[C_S0]
    expo = c[C_EXPO] > 0.5
    vmax = c[C_VMAX]
    inv_gx = 1.0 / gx if gx > 0.0 else 0.0
    inv_gy = 1.0 / gy if gy > 0.0 else 0.0
    inv_kpx = 1.0 / kpx if kpx > 0.0 else 0.0
    inv_kpy = 1.0 / kpy if kpy > 0.0 else 0.0
    inv_kh = 1.0 / kh
    bad = -1
    m_h = m / h
    # the world's force on the soil, summed in registers (not through diag)
    dwx = 0.0; dwy = 0.0; dwz = 0.0
    bufn[:, :, :] = 0.0
    lf[:, :] = 0.0
    for j in range(j0, j1):
        # rows roll: the y-link reactions gathered for this row become
        # current, and the other buffer starts the next row empty
        bufc, bufn = bufn, bufc
        for a in range(3):
            for l in range(nl):
                for i in range(i0, i1):
                    bufn[a, l, i] = 0.0
        for l in range(nl):
            # --- x-links (i, i+1): link force into lf[:, i+1], then gather
            if gx > 0.0 or kpx > 0.0:
                for i in range(i0, i1 - 1):
                    dz = uz[l, j, i + 1] - uz[l, j, i]
                    fe = gx * (dz - px[l, j, i])
                    hm = H[l, j, i] if H[l, j, i] > H[l, j, i + 1] else H[l, j, i + 1]
                    fcap = capx * hm
                    if fe > fcap:
                        fe = fcap
                    elif fe < -fcap:
                        fe = -fcap
                    px[l, j, i] = dz - fe * inv_gx
                    lf[0, i + 1] = fe + cdx * (vz[l, j, i + 1] - vz[l, j, i])
                    dd = ux[l, j, i + 1] - ux[l, j, i]
                    fp = kpx * (dd - hx[l, j, i])
                    if fp > hcapx:
                        fp = hcapx
                    elif fp < -hcapx:
                        fp = -hcapx
                    hx[l, j, i] = dd - fp * inv_kpx
                    lf[1, i + 1] = fp
                for i in range(i0, i1):
                    bufc[2, l, i] += lf[0, i + 1] - lf[0, i]
                    bufc[0, l, i] += lf[1, i + 1] - lf[1, i]
            # --- y-links (j, j+1)
            if j + 1 < j1 and (gy > 0.0 or kpy > 0.0):
                for i in range(i0, i1):
                    dz = uz[l, j + 1, i] - uz[l, j, i]
                    fe = gy * (dz - py[l, j, i])
                    hm = H[l, j, i] if H[l, j, i] > H[l, j + 1, i] else H[l, j + 1, i]
                    fcap = capy * hm
                    if fe > fcap:
                        fe = fcap
                    elif fe < -fcap:
                        fe = -fcap
                    py[l, j, i] = dz - fe * inv_gy
                    f = fe + cdy * (vz[l, j + 1, i] - vz[l, j, i])
                    bufc[2, l, i] += f
                    bufn[2, l, i] -= f
                    dd = uy[l, j + 1, i] - uy[l, j, i]
                    fp = kpy * (dd - hy[l, j, i])
                    if fp > hcapy:
                        fp = hcapy
                    elif fp < -hcapy:
                        fp = -hcapy
                    hy[l, j, i] = dd - fp * inv_kpy
                    bufc[1, l, i] += fp
                    bufn[1, l, i] -= fp
        # --- parent links (anchor for layer 0): compression + shear
        for l in range(nl):
            kv = kv_l[l]
            inv_kv = 1.0 / kv
            kpa = kphia_l[l]
            pre = preload_l[l]
            for i in range(i0, i1):
                n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                if l > 0:
                    rx = ux[l, j, i] - ux[l - 1, j, i]
                    ry = uy[l, j, i] - uy[l - 1, j, i]
                    rz = uz[l, j, i] - uz[l - 1, j, i]
                else:
                    rx = ux[l, j, i]; ry = uy[l, j, i]; rz = uz[l, j, i]
                w = -(rx * n0 + ry * n1 + rz * n2)       # sinkage along the normal
                s = S[l, j, i]
                e = E[l, j, i]
                fe = kv * (w - s - e)
                qc = kpa * H[l, j, i]
                capij = cap[l, j, i]
                # viscosity belongs to the elastic branch: a yielding link is
                # rate-independent (ideal plasticity), so its damper is off
                bufc[3, l, i] = dampv
                bufc[4, l, i] = damph
                if fe > qc:
                    # plastic compaction along the hardening curve, until the
                    # soil depth is used up (then the substratum carries it)
                    s_new = w - e - qc * inv_kv
                    if s_new >= capij - e:
                        s_new = capij - e
                        fe = kv * (w - s_new - e)
                    else:
                        fe = qc
                        bufc[3, l, i] = 1.0
                    S[l, j, i] = s_new
                    H[l, j, i] = _hvar(s_new, n_exp, s0, expo)
                elif fe < -tensa:
                    fe = -tensa
                    s_new = w - e + tensa * inv_kv
                    S[l, j, i] = s_new
                    H[l, j, i] = _hvar(s_new, n_exp, s0, expo)
                fn = pre * n2 + fe
                # tangential displacement and Mohr–Coulomb cap
                tx = rx + w * n0; ty = ry + w * n1; tz = rz + w * n2
                tn2 = tx * tx + ty * ty + tz * tz
                # normal stress on the shear plane: the anchor's, plus, for a
                # surface mass resting on the rock, the load the rock carries
                # (the contact's last force, which then goes to the floor)
                sig = fn
                if l == nl - 1 and uz[l, j, i] <= floor[l, j, i] and ck[j, i] > 0.0:
                    sig += fc[j, i] * (-cn[2, j, i] if cn[2, j, i] < 0.0 else 0.0)
                capt = coha + (sig if sig > 0.0 else 0.0) * tanphi
                if kh * kh * tn2 > capt * capt:
                    tn = math.sqrt(tn2)
                    d_slip = tn - capt * inv_kh
                    sc = d_slip / tn
                    # material flows past: move the node back to the yield surface
                    ux[l, j, i] -= tx * sc; uy[l, j, i] -= ty * sc; uz[l, j, i] -= tz * sc
                    tx -= tx * sc; ty -= ty * sc; tz -= tz * sc
                    bufc[4, l, i] = 1.0
                    slip[l, j, i] += d_slip
                    # excavation: the slip carries soil away, the surface (and
                    # the mass with it) drops, the compression stays as it was
                    room = capij - S[l, j, i] - e
                    de = dig * d_slip
                    de = de if de < room else (room if room > 0.0 else 0.0)
                    E[l, j, i] = e + de
                    ux[l, j, i] -= de * n0; uy[l, j, i] -= de * n1; uz[l, j, i] -= de * n2
                fx = fn * n0 - kh * tx
                fy = fn * n1 - kh * ty
                fz = fn * n2 - kh * tz
                bufc[0, l, i] += fx; bufc[1, l, i] += fy; bufc[2, l, i] += fz
                if l > 0:
                    bufc[0, l - 1, i] -= fx; bufc[1, l - 1, i] -= fy; bufc[2, l - 1, i] -= fz
                else:
                    dwx += fx; dwy += fy; dwz += fz
        # --- integrate the row
        top = nl - 1
        for l in range(nl):
            for i in range(i0, i1):
                ax = bufc[0, l, i] * inv_m
                ay = bufc[1, l, i] * inv_m
                az = bufc[2, l, i] * inv_m - g
                if l == top:
                    ax += fext[0, j, i] * inv_m
                    ay += fext[1, j, i] * inv_m
                    az += fext[2, j, i] * inv_m
                wx = vx[l, j, i] + h * ax
                wy = vy[l, j, i] + h * ay
                wz = vz[l, j, i] + h * az
                fc[j, i] = 0.0 if l == top else fc[j, i]
                if l == top and ck[j, i] > 0.0:
                    # contact first, on the undamped velocity: backward Euler
                    # on the penetration along the contact normal
                    kc = ck[j, i]
                    c0 = cn[0, j, i]; c1 = cn[1, j, i]; c2 = cn[2, j, i]
                    qn = wx * c0 + wy * c1 + wz * c2
                    a = h * (h * kc + cc[j, i])
                    qn_new = (m * qn + h * kc * cpen[j, i] + a * cvn[j, i]) / (m + a)
                    fcn = m * (qn_new - qn) / h
                    if fcn > 0.0:            # repulsive only: otherwise no contact
                        fc[j, i] = fcn
                        dq = qn_new - qn
                        wx += dq * c0; wy += dq * c1; wz += dq * c2
                # then the viscosity of the anchors, implicit (unconditionally
                # stable); the contact answers it at the next step
                n0 = nrm[0, j, i]; n1 = nrm[1, j, i]; n2 = nrm[2, j, i]
                vn = wx * n0 + wy * n1 + wz * n2
                vnd = vn * bufc[3, l, i]
                dh = bufc[4, l, i]
                qx = (wx - vn * n0) * dh + vnd * n0
                qy = (wy - vn * n1) * dh + vnd * n1
                qz = (wz - vn * n2) * dh + vnd * n2
                zn = uz[l, j, i] + h * qz
                rock = cap[l, j, i] <= 0.0
                if zn < floor[l, j, i] or rock:
                    # the rigid substratum: no soil below it. Where the soil
                    # depth is zero the mass is the rock itself and stays put.
                    if rock:
                        zn = uz[l, j, i]
                        qx = 0.0; qy = 0.0; qz = 0.0
                    else:
                        zn = floor[l, j, i]
                        if qz < 0.0:
                            qz = 0.0
                    if l == top and ck[j, i] > 0.0:
                        # a body pressing a mass that lies on the rock presses
                        # the rock: the mass does not move, so the contact is
                        # its penalty on the body's motion, and the rock's
                        # reaction (in diag) grows by as much
                        fr = ck[j, i] * (cpen[j, i] + h * cvn[j, i]) + cc[j, i] * cvn[j, i]
                        if fr > fc[j, i]:
                            dfr = fr - fc[j, i]
                            fc[j, i] = fr
                            wx += dfr * cn[0, j, i] * h * inv_m
                            wy += dfr * cn[1, j, i] * h * inv_m
                            wz += dfr * cn[2, j, i] * h * inv_m
                # what the fixed world did to the soil (anchors' viscosity, rock)
                dwx += (qx - wx) * m_h
                dwy += (qy - wy) * m_h
                dwz += (qz - wz) * m_h
                wx = qx; wy = qy; wz = qz
                ux[l, j, i] += h * wx
                uy[l, j, i] += h * wy
                uz[l, j, i] = zn
                vx[l, j, i] = wx; vy[l, j, i] = wy; vz[l, j, i] = wz
                sp = abs(wx) + abs(wy) + abs(wz)
                if not (sp < vmax) and bad < 0:
                    bad = (l * ny + j) * nx + i
    diag[0] += dwx; diag[1] += dwy; diag[2] += dwz
    return bad
