"""Scripted controllers for the rovers.

A controller is a small object called once per physics step::

    ctrl = controller(t, model, data)   # float64 array, shape [model.nu], clipped
    data.ctrl[:] = ctrl

It finds its actuators by name and by what they drive (through
:func:`mjsoil.vehicles.rovers.info`), never by hard-coded index, so it works for every
bundled rover, every option of :func:`mjsoil.vehicles.rovers.load_model`, and user
rovers that follow the naming conventions (``drive_*`` motors on wheel spin
joints, ``seg_ext_*`` / ``seg_pitch_*`` body-joint servos). It binds to a model
on its first call (or through :func:`make`); ``reset()`` clears its state
(brake anchors, gait phase) for a new episode.

Units: ``ctrl`` is normalised to the actuators' ctrlrange ([-1, 1] on the
bundled rovers). Gains given in physical units (N m/rad, N m s/rad) are divided
by the motor's gear to become controls.

Body-joint servos that a controller does not use are held at 0 (straight,
mid-stroke body).
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import _validate as _v
from . import rovers

__all__ = ["Controller", "ConstantDrive", "Brake", "FullTorque", "SpinInPlace",
           "WheelsOnly", "PeristalticGait", "SlipControl", "create", "make", "names"]


@dataclass(frozen=True)
class _Binding:
    info: rovers.RoverInfo
    lo: np.ndarray            # ctrl lower bounds [nu]
    hi: np.ndarray            # ctrl upper bounds [nu]
    act: np.ndarray           # drive actuator id per driven wheel
    qadr: np.ndarray          # qpos address of its spin joint
    vadr: np.ndarray          # dof address of its spin joint
    gear: np.ndarray          # N m per unit ctrl
    damping: np.ndarray       # spin-joint damping = back-EMF slope [N m s/rad]
    side: np.ndarray          # +1 left, -1 right, 0 centre
    xpos: np.ndarray          # wheel x in the root frame [m]
    ext: np.ndarray           # seg_ext_* actuator ids, front coupling first
    pitch: np.ndarray         # seg_pitch_* actuator ids, front coupling first


def _bind(model: mujoco.MjModel) -> _Binding:
    inf = rovers.info(model)
    lo = np.full(model.nu, -np.inf)
    hi = np.full(model.nu, np.inf)
    lim = model.actuator_ctrllimited.astype(bool)
    lo[lim] = model.actuator_ctrlrange[lim, 0]
    hi[lim] = model.actuator_ctrlrange[lim, 1]
    driven = [k for k, a in enumerate(inf.drive_actuator_ids) if a >= 0]
    if not driven:
        raise ValueError("model has no drive actuator on any wheel spin joint")
    act = np.array([inf.drive_actuator_ids[k] for k in driven], int)
    jid = np.array([inf.wheel_joint_ids[k] for k in driven], int)

    # body-joint servos, ordered front to back by their joint's position
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R = data.xmat[inf.root_body_id].reshape(3, 3)
    p0 = data.xpos[inf.root_body_id]

    def by_x(ids):
        def key(a):
            j = int(model.actuator_trnid[a, 0])
            return -(R.T @ (data.xanchor[j] - p0))[0]
        return np.array(sorted(ids, key=key), int)

    names = {a: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or ""
             for a in inf.joint_actuator_ids}
    ext = by_x([a for a, n in names.items() if "ext" in n and model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT])
    pitch = by_x([a for a, n in names.items() if "pitch" in n and model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT])
    return _Binding(
        info=inf, lo=lo, hi=hi, act=act,
        qadr=model.jnt_qposadr[jid].astype(int), vadr=model.jnt_dofadr[jid].astype(int),
        gear=model.actuator_gear[act, 0].astype(float),
        damping=model.dof_damping[model.jnt_dofadr[jid]].astype(float),
        side=np.array([inf.wheel_side[k] for k in driven], float),
        xpos=np.array([inf.wheel_pos[k][0] for k in driven], float),
        ext=ext, pitch=pitch)


class Controller(abc.ABC):
    """Base class: binds to a model, fills a control vector, clips it.

    ``constant``: True for a controller whose command depends on neither
    time nor state, so that it may be held over many physics steps (one
    compiled ``soil.step(n)`` call) without changing the motion."""

    constant = False

    def __init__(self) -> None:
        self._model: mujoco.MjModel | None = None
        self._b: _Binding | None = None

    def bind(self, model: mujoco.MjModel) -> "Controller":
        if model is not self._model:
            self._b = _bind(model)
            self._model = model
            try:
                self._check(self._b)
            except ValueError:
                self._model = self._b = None
                raise
            self.reset()
        return self

    def reset(self) -> None:
        """Forget episode state (brake anchors, gait phase)."""

    def __call__(self, t: float, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        self.bind(model)
        u = np.zeros(model.nu, dtype=np.float64)
        self._fill(float(t), model, data, u, self._b)
        return np.clip(u, self._b.lo, self._b.hi)

    # subclass hooks
    def _check(self, b: _Binding) -> None:
        pass

    @abc.abstractmethod
    def _fill(self, t, model, data, u, b) -> None:
        """Write the commands at time ``t`` [s] into ``u`` (model.nu,),
        in the actuators' own units, through the binding ``b``."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({args})"


def _unit(name, v):
    return _v.in_range(name, v, -1.0, 1.0)


class ConstantDrive(Controller):
    """Constant throttle with skid steering.

    Left wheels get ``throttle - steer``, right wheels ``throttle + steer``
    (``steer > 0`` turns left, counter-clockwise seen from above); wheels on
    the centre line (planar rovers) get ``throttle``. Body joints held at 0.
    """

    def __init__(self, throttle: float = 1.0, steer: float = 0.0) -> None:
        super().__init__()
        self.throttle = _unit("throttle", throttle)
        self.steer = _unit("steer", steer)

    constant = True

    def _fill(self, t, model, data, u, b):
        u[b.act] = self.throttle - self.steer * b.side


class WheelsOnly(ConstantDrive):
    """Marsokhod rolling on its six wheels, body held straight (no inching)."""

    def __init__(self, throttle: float = 1.0, steer: float = 0.0) -> None:
        super().__init__(throttle, steer)


class FullTorque(Controller):
    """Every wheel motor at +1 (stall torque): wheels spin in place and dig
    when traction runs out. Body joints held at 0."""

    constant = True

    def _fill(self, t, model, data, u, b):
        u[b.act] = 1.0


SpinInPlace = FullTorque


class SlipControl(Controller):
    """Traction control: each driven wheel is spun just fast enough for the
    slip ``target`` at the speed its centre makes (a planetary rover's
    defence against slip sinkage: a wheel that spins faster digs itself in).

    Wheel k's centre moves at v [m/s] along its heading; its target spin is
    ``ω* = max(v, v_min) / (r (1 - target))`` (r the tyre radius; ``v_min``
    [m/s] keeps a stalled rover crawling instead of stopping), and its motor
    command the DC motor's torque for ω* (back-EMF ``damping · ω*``) plus a
    proportional term ``kp (ω* - ω)`` [N m s/rad], divided by the gear and
    held in [0, ``throttle``]. :meth:`slip` gives the measured slip
    ``(ω r - v) / max(|ω r|, |v|, v_min)``. Body joints held at 0.
    """

    def __init__(self, target: float = 0.5, throttle: float = 1.0, v_min: float = 0.3,
                 kp: float = 80.0) -> None:
        super().__init__()
        self.target = _v.in_range("target", target, 0.0, 1.0, hi_open=True)
        self.throttle = _v.in_range("throttle", throttle, 0.0, 1.0)
        self.v_min = _v.positive("v_min", v_min, "m/s")
        self.kp = _v.nonnegative("kp", kp, "N m s/rad")
        self._vel = np.zeros(6)

    def _check(self, b):
        # the driven wheels' indices in the rover's wheel list, once per model
        self._driven = [k for k, a in enumerate(b.info.drive_actuator_ids) if a >= 0]

    def _speeds(self, model, data, b):
        """(v, ω r) of each driven wheel [m/s]."""
        inf = b.info
        v = np.empty(len(b.act))
        for n, k in enumerate(self._driven):
            a = data.xaxis[inf.wheel_joint_ids[k]]
            f = np.cross(a, (0.0, 0.0, 1.0))
            nf = np.linalg.norm(f)
            f = f / nf if nf > 1e-9 else np.array([1.0, 0.0, 0.0])
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY,
                                     inf.wheel_body_ids[k], self._vel, 0)
            v[n] = float(self._vel[3:] @ f)
        return v, data.qvel[b.vadr] * inf.wheel_radius

    def slip(self, model, data) -> np.ndarray:
        """Measured slip of each driven wheel (see the class docstring)."""
        b = self.bind(model)._b
        v, wr = self._speeds(model, data, b)
        return (wr - v) / np.maximum(np.maximum(np.abs(wr), np.abs(v)), self.v_min)

    def _fill(self, t, model, data, u, b):
        v, wr = self._speeds(model, data, b)
        r = b.info.wheel_radius
        w_star = np.maximum(v, self.v_min) / (r * (1.0 - self.target))
        tau = b.damping * w_star + self.kp * (w_star - wr / r)
        u[b.act] = np.clip(tau / b.gear, 0.0, self.throttle)


def _hold(q, qd, q_lock, kp, kd, gear):
    """P-D hold of wheel angles, as motor commands: tau = -kp (q - q_lock) - kd qd."""
    return (-kp * (q - q_lock) - kd * qd) / gear


class Brake(Controller):
    """Wheels held with the motors (a motor cannot add damping, so this is a P-D
    servo toward zero wheel speed about the angle at which braking began):
    ``tau = -kp (q - q_lock) - kd qdot``, saturating at the motor's stall torque.

    kp [N m/rad], kd [N m s/rad]."""

    def __init__(self, kp: float = 200.0, kd: float = 8.0) -> None:
        super().__init__()
        self.kp = _v.nonnegative("kp", kp, "N m/rad")
        self.kd = _v.nonnegative("kd", kd, "N m s/rad")
        self._lock = None

    def reset(self) -> None:
        self._lock = None

    def _fill(self, t, model, data, u, b):
        q = data.qpos[b.qadr]
        if self._lock is None:
            self._lock = q.copy()
        u[b.act] = _hold(q, data.qvel[b.vadr], self._lock, self.kp, self.kd, b.gear)


def _smooth(s: float) -> float:
    """0 -> 1 with zero slope at both ends (cosine ramp)."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * s)


class PeristalticGait(Controller):
    """Inch-worm (peristaltic) locomotion for segmented rovers (marsokhod,
    climber2d): the body joints move the vehicle, the wheels only anchor or roll.

    The wheels are grouped by body segment (the rigid parts between the
    ``seg_ext_*`` joints), front to rear, and the ``seg_ext_*`` servos change
    the distance between neighbouring segments.

    ``pattern="inchworm"`` (default), two phases per ``period`` [s]:

    1. *Contract.* The front wheels are locked (P-D hold with the motors, as
       :class:`Brake`); every other wheel is free; all couplings contract from
       +stroke to -stroke, pulling the middle and rear segments forward.
    2. *Extend.* The rear wheels are locked, the others free; all couplings
       extend, pushing the middle and front segments forward.

    Each segment moves by the sum of the couplings' strokes behind it (phase 1)
    or ahead of it (phase 2), so every cycle moves the whole vehicle by
    ``2 * stroke * range`` per coupling: 0.29 m for marsokhod at the default
    ``stroke=0.9`` (two couplings of +-0.08 m, 0.144 m/s at ``period=2``) and
    0.144 m for climber2d, with no wheel slip: locked wheels do not turn and
    free wheels roll. Phase changes fall at the ends of the stroke, where the
    servo targets (a cosine) are at rest, so the anchors are switched at zero
    body speed. ``stroke < 1`` keeps the servos off the joint limits.

    ``pattern="wave"``: a travelling wave with N phases for N wheel groups:
    only one group moves at a time and all others anchor it (front first,
    then middle, then rear). Slower (one stroke per cycle) but with two
    thirds of the weight on the anchors, better on weak soil.

    A *free* wheel is not simply unpowered: its motor cancels its own back-EMF
    (``tau = damping * omega``), so it spins as freely as a bearing.
    ``assist`` in [-1, 1] adds that throttle to the free wheels (rolling and
    inching at once, e.g. to get the middle axle over an edge); 0 by default,
    so that the body joints alone move the vehicle.

    ``lift`` in [-1, 1] (normalised pitch) raises the front segment during the
    phases in which it moves (a bump ``lift * sin``), to put the front wheel
    onto a step or a ridge of soil (the paper's Fig. 9 climber). Pitch servos
    are otherwise held at 0. On rigid ground the gait alone does not climb a
    step of more than a few cm: the middle axle stalls at the edge, because
    the one anchored front wheel cannot resist the pull needed to lift it
    (driving, e.g. :class:`ConstantDrive`, takes climber2d up a 15 cm step).
    The first half period ramps the stroke in smoothly from mid-stroke.
    """

    def __init__(self, period: float = 2.0, stroke: float = 0.9, pattern: str = "inchworm",
                 lift: float = 0.0, assist: float = 0.0, kp: float = 200.0,
                 kd: float = 8.0) -> None:
        super().__init__()
        self.period = _v.positive("period", period, "s")
        self.stroke = _v.in_range("stroke", stroke, 0.0, 1.0, lo_open=True)
        self.pattern = _v.choice("pattern", pattern, ("inchworm", "wave"))
        self.lift = _unit("lift", lift)
        self.assist = _unit("assist", assist)
        self.kp = _v.nonnegative("kp", kp, "N m/rad")
        self.kd = _v.nonnegative("kd", kd, "N m s/rad")
        self._phase = None
        self._lock = None
        self._groups = None

    def _check(self, b: _Binding) -> None:
        if len(b.ext) == 0:
            raise ValueError(f"PeristalticGait needs seg_ext_* actuators; rover {b.info.name!r} has none")
        # wheel groups = the rigid segments between the seg_ext_* joints: wheels
        # whose chain to the root crosses the same ext joints ride together
        m = self._model
        ext_j = {int(m.actuator_trnid[a, 0]) for a in b.ext}
        keys = []
        for k in range(len(b.act)):
            body = int(m.jnt_bodyid[b.info.wheel_joint_ids[
                b.info.drive_actuator_ids.index(int(b.act[k]))]])
            crossed = set()
            while body > 0:
                j0, nj = int(m.body_jntadr[body]), int(m.body_jntnum[body])
                crossed |= ext_j.intersection(range(j0, j0 + nj))
                body = int(m.body_parentid[body])
            keys.append(frozenset(crossed))
        groups = [[k for k in range(len(b.act)) if keys[k] == key] for key in dict.fromkeys(keys)]
        groups.sort(key=lambda g: -float(np.mean(b.xpos[g])))
        if len(groups) < 2:
            raise ValueError("PeristalticGait needs at least two wheel groups along x")
        if self.pattern == "wave" and len(groups) != len(b.ext) + 1:
            raise ValueError(f"pattern='wave' needs one seg_ext_* per gap between wheel groups: "
                             f"{len(groups)} groups, {len(b.ext)} couplings")
        self._groups = [np.array(g, int) for g in groups]

    def reset(self) -> None:
        self._phase = None
        self._lock = None

    def _targets(self, t):
        """(phase index, moving group indices, ext targets in [-1, 1],
        front group moving?, progress in the phase in [0, 1))."""
        b = self._b
        ng = len(self._groups)
        ramp = _smooth(t / (0.5 * self.period))
        if self.pattern == "inchworm":
            c = t / self.period
            phase = int(math.floor(2 * c)) % 2
            e = ramp * math.cos(2 * math.pi * c)
            ext = np.full(len(b.ext), e)
            moving = list(range(1, ng)) if phase == 0 else list(range(0, ng - 1))
            s = (2 * c) % 1.0
            return phase, moving, ext, phase == 1, s
        c = t / self.period
        phase = int(math.floor(ng * c)) % ng
        s = (ng * c) % 1.0
        ext = np.full(len(b.ext), -1.0)
        if phase < len(b.ext):
            ext[phase] = -math.cos(math.pi * s)
        if phase >= 1:
            ext[phase - 1] = math.cos(math.pi * s)
        return phase, [phase], ramp * ext, phase == 0, s

    def _fill(self, t, model, data, u, b):
        phase, moving, ext, front_moves, s = self._targets(t)
        q = data.qpos[b.qadr]
        qd = data.qvel[b.vadr]
        if phase != self._phase or self._lock is None:
            self._phase = phase
            self._lock = q.copy()          # anchors hold where they are now
        free = np.zeros(len(b.act), bool)
        for gi in moving:
            free[self._groups[gi]] = True
        hold = _hold(q, qd, self._lock, self.kp, self.kd, b.gear)
        spin = b.damping * qd / b.gear + self.assist   # cancel back-EMF: a free wheel
        u[b.act] = np.where(free, spin, hold)
        # keep the anchors' lock angles current for the free wheels
        self._lock[free] = q[free]
        u[b.ext] = self.stroke * ext
        if len(b.pitch):
            u[b.pitch] = 0.0
            if self.lift and front_moves:
                u[b.pitch[0]] = self.lift * math.sin(math.pi * s)


_REGISTRY = {
    "constant_drive": ConstantDrive,
    "brake": Brake,
    "full_torque": FullTorque,
    "spin_in_place": SpinInPlace,
    "wheels_only": WheelsOnly,
    "peristaltic": PeristalticGait,
    "slip_control": SlipControl,
}


def names() -> list[str]:
    """Names accepted by :func:`make`."""
    return list(_REGISTRY)


def create(name: str, **kw) -> Controller:
    """Controller ``name`` with keyword arguments ``kw``, not yet bound to a
    model; ValueError on an unknown name or argument."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid: {', '.join(_REGISTRY)}")
    try:
        return _REGISTRY[name](**kw)
    except TypeError as e:
        raise ValueError(f"controller {name!r}: {e}") from None


def make(name: str, model: mujoco.MjModel, **kw) -> Controller:
    """Build controller ``name`` with keyword arguments ``kw`` and bind it to ``model``
    (which checks that the rover has the actuators it needs)."""
    return create(name, **kw).bind(model)
