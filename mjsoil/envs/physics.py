"""The env's physics (dm_control's *physics*): the rover's MjModel with the
soil's visual height field, the soil coupled to it
(:func:`mjsoil.cosim.coupler.attach`), the start pose at reset, the control
step and the wheels' state.

The model is built once; a reset restores the pristine soil (or attaches a
freshly sampled one) and ``mj_resetData``, so no state survives an episode.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from .. import _validate as v
from .._numba import njit
from ..cosim.coupler import attach, point_velocity
from ..soil import terrain as _terrain
from ..soil.carpet import SoilDivergenceError
from ..vehicles import rovers as _rovers

__all__ = ["RoverPhysics", "ENV_TIMESTEP"]

#: physics step [s] of the bundled rovers in the env (their MJCF says 2 ms)
ENV_TIMESTEP = 0.0025
_V_EPS = 0.05   # [m/s] speed below which slip is not meaningful


@njit(inline="always")
def _bilinear_at(z, x0, dx, nx, y0, dy, ny, x, y):
    """Bilinear lookup in grid ``z`` (ny, nx) at the point (x, y), clamped to
    the grid; a single row (2D chain) is interpolated along x only."""
    fx = min(max((x - x0) / dx, 0.0), nx - 1.000001)
    i0 = int(fx)
    tx = fx - i0
    if ny == 1:
        return z[0, i0] * (1 - tx) + z[0, i0 + 1] * tx
    fy = min(max((y - y0) / dy, 0.0), ny - 1.000001)
    j0 = int(fy)
    ty = fy - j0
    return ((z[j0, i0] * (1 - tx) + z[j0, i0 + 1] * tx) * (1 - ty)
            + (z[j0 + 1, i0] * (1 - tx) + z[j0 + 1, i0 + 1] * tx) * ty)


@njit
def _bilinear(z, x0, dx, nx, y0, dy, ny, x, y):
    """:func:`_bilinear_at` at the points ``x, y`` (arrays of one shape)."""
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        out[k] = _bilinear_at(z, x0, dx, nx, y0, dy, ny, x[k], y[k])
    return out


@njit
def _wheel_slip(cvel, xpos, subtree_com, rootid, xaxis, qvel, wb, wj, wv, radius, eps, spin,
                slip):
    """Per wheel k: ``spin`` [rad/s] of its joint and the longitudinal slip
    (w r - v) / max(|w r|, |v|, eps), with v [m/s] the wheel centre's speed
    along its heading (the axle x world up); ``cvel`` is each body's spatial
    velocity (angular, linear) about its tree's centre of mass."""
    for k in range(wb.shape[0]):
        b = wb[k]; r = rootid[b]
        a0 = xaxis[wj[k], 0]; a1 = xaxis[wj[k], 1]
        nf = math.hypot(a0, a1)
        f0, f1 = (a1 / nf, -a0 / nf) if nf > 1e-9 else (1.0, 0.0)
        vx, vy, _, _, _, _ = point_velocity(cvel, subtree_com, b, r,
                                            xpos[b, 0], xpos[b, 1], xpos[b, 2])
        v = vx * f0 + vy * f1
        spin[k] = qvel[wv[k]]
        wr = spin[k] * radius
        slip[k] = (wr - v) / max(abs(wr), abs(v), eps)


def frame_skip_for(control_rate, frame_skip, dt: float) -> int:
    """Physics steps per action from ``frame_skip`` or ``control_rate`` [Hz]
    (default 20 Hz) at the physics step ``dt`` [s]."""
    if frame_skip is not None:
        if isinstance(frame_skip, bool) or not isinstance(frame_skip, (int, np.integer)) \
                or frame_skip < 1:
            raise ValueError(f"frame_skip = {frame_skip!r} is invalid: an integer >= 1")
        if control_rate is not None and abs(1.0 / (frame_skip * dt) - float(control_rate)) > 1e-6:
            raise ValueError(f"frame_skip = {frame_skip} and control_rate = {control_rate} Hz "
                             f"disagree (timestep {dt} s): give one of them")
        return int(frame_skip)
    rate = 20.0 if control_rate is None else float(control_rate)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"control_rate = {control_rate!r} is invalid: valid range is (0, "
                         f"{1 / dt:g}] Hz")
    fs = 1.0 / (rate * dt)
    if fs < 1 - 1e-9 or abs(fs - round(fs)) > 1e-6:
        raise ValueError(f"control_rate = {rate:g} Hz is invalid with the model's timestep "
                         f"{dt} s: 1 / (rate * timestep) = {fs:.4g} must be a whole number "
                         f"of physics steps (e.g. {1 / (dt * max(1, round(fs))):g} Hz)")
    return int(round(fs))


class RoverPhysics:
    """The rover on its soil bin, laid out for a task: the bin reaches
    ``task.behind`` m behind the start, ``task.ahead`` m past the goal
    (``goal_distance`` [m] ahead in +x) and ``task.half_width`` m either side.
    ``timestep`` [s] (None: :data:`ENV_TIMESTEP` for a bundled rover, the
    MJCF's own otherwise); ``cell`` [m] (None: 0.025, or the accuracy's);
    ``accuracy``: ``attach(accuracy=)`` (the step is refined to a whole
    fraction of the control period when neither ``timestep`` nor
    ``frame_skip`` was given); ``terrain`` None: the task's; ``refinement``: the
    coupler's ``refinement=`` dict or None; ``headroom`` [m]: extra height of
    the visual height field for randomised roughness; ``width, height``: the
    offscreen frame [px]."""

    def __init__(self, rover, *, grousers, tires, timestep, control_rate, frame_skip, params,
                 terrain, task, goal_distance, cell, refinement, headroom, width, height,
                 accuracy=None):
        from ..tools import render as _render

        # ---- the rover alone: layout, actuators, the soil it needs ---------
        xml = _rovers.load_xml(rover, grousers=grousers, tires=tires)
        model0 = mujoco.MjModel.from_xml_string(xml)
        user_step = timestep is not None
        if timestep is None and isinstance(rover, str) and rover in _rovers.names():
            timestep = ENV_TIMESTEP
        if timestep is not None:
            timestep = v.in_range("timestep", timestep, 1e-4, 0.01, "s")
            model0.opt.timestep = timestep
        if model0.nu == 0:
            raise ValueError("the rover model has no actuators: the env's action drives the "
                             "model's actuators (e.g. <motor name='drive_*' joint=...> on "
                             "the wheel spin joints)")
        info0 = _rovers.info(model0)
        data0 = mujoco.MjData(model0)
        mujoco.mj_kinematics(model0, data0)
        self.dims = 2 if info0.planar else 3
        self.start_xy = np.array(data0.xpos[info0.root_body_id][:2], float)
        dt = float(model0.opt.timestep)
        self.frame_skip = frame_skip_for(control_rate, frame_skip, dt)
        self.dt = dt * self.frame_skip
        x0, y0 = self.start_xy
        self.goal_x = float(x0 + goal_distance)
        self.extent = (x0 - task.behind, self.goal_x + task.ahead, y0 - task.half_width,
                       y0 + task.half_width)
        self.cell = cell
        self.params = params
        self.base_terrain = task.terrain(x0) if terrain is None else _terrain.get(terrain)
        self._refinement = refinement
        self.accuracy = accuracy
        self._user_cell = cell
        if cell is None and accuracy is None:
            cell = self.cell = 0.025
        if accuracy is not None and not user_step and frame_skip is None:
            # the env owns its model: a step too coarse for the accuracy is
            # refined to a whole fraction of the control period
            from ..cosim import accuracy as _acc
            from ..cosim._model import custom, select_geoms
            need = _acc.max_step(accuracy, model0, select_geoms(
                model0, custom(model0, "mjsoil/geoms"), None))
            if need is not None and dt > need:
                period = dt * self.frame_skip
                k = math.ceil(period / need - 1e-9)
                dt = period / k
                model0.opt.timestep = dt
                self.frame_skip = k
        probe = attach(model0, data0, preset=params, terrain=self.base_terrain,
                       extent=self.extent, cell=cell, dims=self.dims, accuracy=accuracy)
        if accuracy is not None:
            self.cell = float(probe.report["accuracy"]["cell"])
        cm0 = probe.carpet.model
        self._width2d = float(cm0.dy) if self.dims == 2 else None
        layout = _render.layout_for(cm0)
        if headroom > 0:          # room for the roughest terrain that can be drawn
            layout = dataclasses.replace(layout, z0=layout.z0 - 4 * headroom,
                                         zsize=layout.zsize + 8 * headroom)
        del probe, model0, data0

        # ---- the physics: rover + visual soil height field, and the soil ----
        self.model = mujoco.MjModel.from_xml_string(
            _render.scene_xml(xml, layout, width=width, height=height))
        self.model.opt.timestep = dt
        self.data = mujoco.MjData(self.model)
        self.info = _rovers.info(self.model)
        self._bind()
        self.set_soil(params, self.base_terrain)
        m = self.model
        self._mass0 = (m.body_mass.copy(), m.body_inertia.copy())
        self._rover_bodies = np.array(_rovers._subtree(m, self.info.root_body_id), int)
        self._mass_scaled = False

    # ------------------------------------------------------------- building
    def _bind(self):
        """Indices into the model that the step needs."""
        m, inf = self.model, self.info
        self.nw = len(inf.wheel_body_ids)
        root = inf.root_body_id
        j0, nj = int(m.body_jntadr[root]), int(m.body_jntnum[root])
        root_joints = list(range(j0, j0 + nj))
        self.free = None
        slide = [None, None, None]          # qpos address of a root slide along x, y, z
        for j in root_joints:
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                self.free = int(m.jnt_qposadr[j])
            elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                ax = np.abs(m.jnt_axis[j])
                k = int(np.argmax(ax))
                if ax[k] > 1 - 1e-9:
                    slide[k] = int(m.jnt_qposadr[j])
        self._slide_x, self._slide_y, self._slide_z = slide
        wheel_sub = set()
        for b in inf.wheel_body_ids:
            wheel_sub.update(_rovers._subtree(m, int(b)))
        body_j = [j for j in range(m.njnt) if j not in root_joints
                  and int(m.jnt_bodyid[j]) not in wheel_sub
                  and int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                             int(mujoco.mjtJoint.mjJNT_SLIDE))]
        self.jq = m.jnt_qposadr[body_j].astype(np.intp)
        self.jv = m.jnt_dofadr[body_j].astype(np.intp)
        self.nj = len(body_j)
        wj = np.array(inf.wheel_joint_ids, int)
        self._wv = m.jnt_dofadr[wj].astype(np.intp)
        self._wj = wj
        self.wheel_bodies = np.array(inf.wheel_body_ids, np.int64)
        self._rootid = np.ascontiguousarray(m.body_rootid, dtype=np.int64)
        self._wheel_geoms = np.array(inf.wheel_geoms_flat, int)
        # action in [-1, 1] -> ctrl: the middle and half-width of each ctrlrange
        lim = m.actuator_ctrllimited.astype(bool)
        lo = np.where(lim, m.actuator_ctrlrange[:, 0], -1.0)
        hi = np.where(lim, m.actuator_ctrlrange[:, 1], 1.0)
        self.ctrl_mid = np.where(lim, 0.5 * (lo + hi), 0.0)
        self.ctrl_half = np.where(lim, 0.5 * (hi - lo), 1.0)

    def set_soil(self, params, terrain):
        """Attach a soil of ``params`` on ``terrain`` (the coupler indices of
        each wheel's geoms follow: treads of deformable tyres are bodies of
        their own, under the wheel)."""
        kw = {} if self._refinement is None else dict(refinement=dict(self._refinement))
        # with an accuracy the coupler chooses again (the same choice: the
        # same bodies), so that the user's own cell is what it keeps
        acc = dict(cell=self.cell) if self.accuracy is None else dict(
            accuracy=self.accuracy, cell=self._user_cell)
        s = self.soil = attach(self.model, self.data, preset=params, terrain=terrain,
                               extent=self.extent, dims=self.dims, **acc,
                               width=self._width2d, **kw)
        m, inf = self.model, self.info
        owner = np.full(len(s.geom_ids), -1, np.intp)
        for k, (gs, b) in enumerate(zip(inf.wheel_geom_ids, inf.wheel_body_ids)):
            owner[np.isin(s.geom_body, sorted({int(m.geom_bodyid[g]) for g in gs} | {int(b)}))] = k
        self._gwheel = np.asarray(owner, dtype=np.int64)  # wheel of each coupler geom, -1 none
        self._gsel = np.nonzero(owner >= 0)[0]
        self._gsel_wheel = owner[self._gsel]
        cm = s.carpet.model
        self.rest = np.ascontiguousarray(cm.rest_z[-1])
        if not np.shares_memory(self.rest, cm.rest_z):
            raise RuntimeError("the rest surface must be the carpet's own (a tiled soil's "
                               "window moves it in place)")

    @property
    def grid(self):
        """(x0, dx, nx, y0, dy, ny) of the soil's nodes (:attr:`rest` on them),
        read each time: a tiled soil's window moves with the rover (its node
        coordinates and :attr:`rest` change in place)."""
        cm = self.soil.carpet.model
        return (float(cm.x[0]), float(cm.dx), int(cm.nx), float(cm.y[0]), float(cm.dy),
                int(cm.ny))

    # --------------------------------------------------------------- reset
    def reset(self, rng, *, soil=None, mass_scale=None, noise: float, settle_time: float):
        """Start an episode: the pristine soil (or a new one, ``soil`` =
        (params, terrain)), every rover body's mass and inertia times
        ``mass_scale`` (None: as built), the start pose with ``noise``
        (:meth:`_place`), then ``settle_time`` [s] of neutral controls so
        that the rover rests in the soil."""
        m, d = self.model, self.data
        if soil is not None:
            self.set_soil(*soil)
        else:
            self.soil.reset()
        if mass_scale is not None or self._mass_scaled:   # always from the stored originals
            s = 1.0 if mass_scale is None else mass_scale
            b = self._rover_bodies
            m.body_mass[:] = self._mass0[0]
            m.body_inertia[:] = self._mass0[1]
            m.body_mass[b] *= s
            m.body_inertia[b] *= s
            mujoco.mj_setConst(m, d)
            self._mass_scaled = mass_scale is not None
        mujoco.mj_resetData(m, d)
        self._place(rng, noise)
        mujoco.mj_forward(m, d)
        d.ctrl[:] = self.ctrl_mid
        n_settle = int(round(settle_time / m.opt.timestep))
        try:
            self.soil.step(n_settle)
        except SoilDivergenceError as e:
            raise RuntimeError(
                f"the rover did not come to rest on the soil at reset: {e}. In this env, give "
                f"a smaller physics step with timestep= (now {m.opt.timestep} s; e.g. "
                f"timestep=0.001 for the near-rigid presets)") from e
        self.soil.timers.reset()
        self.weight = float(m.body_subtreemass[self.info.root_body_id]) * float(-m.opt.gravity[2])
        f = self.soil.wrench_geom[self._gsel, 2]
        self.force = np.bincount(self._gsel_wheel, weights=f, minlength=self.nw)

    def _place(self, rng, s):
        """Start pose: qpos0, raised so the lowest wheel point clears the soil's
        rest surface under it by 2 mm, with x, y uniform in ±s [m] (and yaw in
        ±2.5 s [rad] for a free-floating rover)."""
        m, d = self.model, self.data
        dx, dy = (rng.uniform(-s, s, 2) if s > 0 else (0.0, 0.0))
        yaw = float(rng.uniform(-2.5 * s, 2.5 * s)) if s > 0 and self.free is not None else 0.0
        if self.free is not None:
            a = self.free
            d.qpos[a] += dx
            d.qpos[a + 1] += dy
            if yaw:
                q = np.empty(4)
                mujoco.mju_mulQuat(q, np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]),
                                   d.qpos[a + 3:a + 7].copy())
                d.qpos[a + 3:a + 7] = q
        else:
            if self._slide_x is not None:
                d.qpos[self._slide_x] += dx
            if self._slide_y is not None:
                d.qpos[self._slide_y] += dy
        mujoco.mj_kinematics(m, d)
        # clearance of every wheel geom above the rest surface under it
        gap = math.inf
        for g in self._wheel_geoms:
            p = d.geom_xpos[g]
            low = float(p[2]) - _rovers.geom_support(m, int(g), d.geom_xmat[g], np.array([0.0, 0.0, 1.0]))
            r = float(m.geom_rbound[g])
            xs = p[0] + np.array([-r, 0.0, r, 0.0, 0.0])
            ys = p[1] + np.array([0.0, 0.0, 0.0, -r, r])
            top = float(np.max(_bilinear(self.rest, *self.grid, xs, ys)))
            gap = min(gap, low - top)
        lift = 0.002 - gap
        if self.free is not None:
            d.qpos[self.free + 2] += lift
        elif self._slide_z is not None:
            d.qpos[self._slide_z] += lift

    # ---------------------------------------------------------------- step
    def step(self, ctrl, n: int, controller=None):
        """``n`` physics steps holding ``ctrl`` (or with ``ctrl =
        controller(t, model, data)`` at every step); afterwards ``force`` is
        each wheel's vertical soil force [N], mean over the steps. Returns
        (actuator work [J], the divergence message or None)."""
        m, d, soil = self.model, self.data, self.soil
        work0, wsum0 = soil.motor_work, soil.geom_wrench_sum
        steps0 = soil.timers.steps
        diverged = None
        try:
            if controller is None:
                # the action is held: all n physics steps in one compiled call
                d.ctrl[:] = ctrl
                soil.step(n)
            else:
                for _ in range(n):
                    d.ctrl[:] = controller(d.time, m, d)
                    soil.step(1)
        except SoilDivergenceError as e:
            diverged = str(e)
        energy = soil.motor_work - work0
        steps = max(soil.timers.steps - steps0, 1)
        fz = (soil.geom_wrench_sum - wsum0)[self._gsel, 2]
        self.force = np.bincount(self._gsel_wheel, weights=fz, minlength=self.nw) / steps
        return energy, diverged

    def timer_values(self):
        """The coupler's accumulated phase times [s], by phase name."""
        return {k[:-2]: float(val) for k, val in self.soil.timers.as_dict().items()
                if k.endswith("_s")}

    def actuator_names(self):
        return [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"actuator{i}"
                for i in range(self.model.nu)]

    # -------------------------------------------------------------- queries
    def wheel_state(self):
        """Per-wheel spin rate [rad/s], slip and sinkage [m], kept as ``slip``
        and ``sink``."""
        d = self.data
        w = np.empty(self.nw)
        slip = np.empty(self.nw)
        _wheel_slip(d.cvel, d.xpos, d.subtree_com, self._rootid, d.xaxis, d.qvel,
                    self.wheel_bodies, self._wj, self._wv, self.info.wheel_radius, _V_EPS, w, slip)
        self.slip = slip
        self.sink = self.soil.sinkage_by_group(self._gwheel, np.empty(self.nw))
        return w, slip, self.sink

    def off_soil(self) -> bool:
        """A wheel centre within one wheel radius of the bin's edge."""
        x0, x1, y0, y1 = self.extent
        p = self.data.xpos[self.wheel_bodies]
        r = self.info.wheel_radius
        off = (p[:, 0] < x0 + r) | (p[:, 0] > x1 - r)
        if self.dims == 3:
            off |= (p[:, 1] < y0 + r) | (p[:, 1] > y1 - r)
        return bool(off.any())

