"""Batched Newton replay of recorded commands, with the candidate effects on top of a nominal arm.

One Newton model holds ``n_worlds`` copies of the arm. Each world carries its own effect parameters, so
a CMA-ES population, a set of hypotheses and a set of multiple-shooting windows all run in one batched
replay. The drive torque is computed explicitly per substep by a Warp kernel on the model's device
(PD at the recording's gains, dead-zone backlash, belt coupling, torque clamp; the command delay is
applied to the held command stream) and written
to ``control.joint_f``; Coulomb friction, viscous damping and armature use Newton's joint fields (MuJoCo
frictionloss / damping / armature), payload mass changes the racket body's mass.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from legged_badminton.actuators.model import motor_torque
from legged_badminton.errors import ConfigError, InputError

wp.config.quiet = True

# Parameter names of the simulator, shape (n_worlds, J) unless listed in WORLD_PARAMS (shape (n_worlds,)).
JOINT_PARAMS = ("friction", "damping", "armature", "delay", "width", "limit", "kp_scale", "kd_scale", "offset")
WORLD_PARAMS = ("ratio", "mass")
MAX_DELAY = 0.05  # [s] longest command delay modelled


@dataclass(frozen=True)
class RobotSpec:
    """What the tool needs to know about a robot (names in recording order of the model's DOFs)."""

    name: str
    mjcf: str
    joint_names: tuple[str, ...]
    kp: np.ndarray
    kd: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_limit: np.ndarray
    effort_limit: np.ndarray
    payload_body: str = "racket"
    belt_pair: tuple[str, str] | None = ("SH_FLE", "EL_FLE")


@dataclass
class Nominal:
    """The model the recording is compared against. Effects are added on top of these values."""

    kind: str
    friction: np.ndarray
    damping: np.ndarray
    armature: np.ndarray
    limit: np.ndarray  # [N·m] drive torque clamp, inf = none
    ratio: float  # belt ratio (0: independent joints)
    present: tuple[str, ...] = ()  # effects the nominal already contains (never reported as missing)
    sat: np.ndarray | None = None  # DC-motor law: stall torque [N·m] (None: constant clamp only)
    omega_lim: np.ndarray | None = None  # DC-motor law: no-load speed [rad/s]
    kp: np.ndarray | None = None  # the actuator config's gains (the replay uses the recording's)
    kd: np.ndarray | None = None


def _dynaarm_spec() -> RobotSpec:
    from legged_badminton.assets import robot_path

    path = robot_path("dynaarm")
    if not path.exists():
        raise ConfigError(f"robot: description {path} is missing")
    names = ("SH_ROT", "SH_FLE", "EL_FLE", "FA_ROT", "WRIST_1", "WRIST_2")
    kp, kd = _default_gains(names)
    return RobotSpec(
        name="dynaarm",
        mjcf=str(path),
        joint_names=names,
        kp=kp,
        kd=kd,
        q_lower=np.array([-4.312, -1.721, 0.0, -4.712, -1.821, -4.712]),
        q_upper=np.array([4.312, 1.721, 3.092, 4.712, 1.821, 4.712]),
        qd_limit=np.full(6, 17.0),  # 2024 ETH description figure (robot_figures.md B5)
        effort_limit=np.full(6, 40.0),
    )


def _default_gains(names) -> tuple[np.ndarray, np.ndarray]:
    """Default arm PD gains: the project's actuator config when present, else the B5 third-party figures."""
    res = _project_actuators(names)
    return res.kp.astype(float), res.kd.astype(float)


def _project_actuators(names, groups=None):
    from legged_badminton.actuators import dynaarm, resolve_actuators

    return resolve_actuators({"arm": dynaarm()} if groups is None else groups, list(names))


ROBOTS = {"dynaarm": _dynaarm_spec}


def robot_spec(name: str) -> RobotSpec:
    """The spec of a known robot; ConfigError naming the known ones otherwise."""
    if name not in ROBOTS:
        raise ConfigError(f"robot: unknown robot {name!r}; expected one of {sorted(ROBOTS)}")
    return ROBOTS[name]()


def nominal_model(spec: RobotSpec, kind: str) -> Nominal:
    """``ideal``: rigid-body arm, ideal PD, none of the ten effects. ``project``: the training env's arm."""
    j = len(spec.joint_names)
    if kind == "ideal":
        return Nominal("ideal", np.zeros(j), np.zeros(j), np.zeros(j), np.full(j, np.inf), 0.0)
    if kind == "project":
        return _project_nominal(spec)
    raise ConfigError(f"nominal: expected 'ideal' or 'project', got {kind!r}")


def _project_nominal(spec: RobotSpec) -> Nominal:
    """The arm as the training env simulates it: the project's DynaArm actuator config (friction, joint damping,
    armature, DC-motor torque-speed clamp, belt ratio)."""
    return nominal_from_groups(spec, None)


def nominal_from_groups(spec: RobotSpec, groups) -> Nominal:
    """The nominal of actuator groups (``{name: ActuatorGroupCfg}``, e.g. after ``apply_actuator_override``; None:
    the project's DynaArm config) with their gains: (friction, joint damping, armature, DC-motor clamp, belt)."""
    res = _project_actuators(spec.joint_names, groups)
    el = spec.joint_names.index(spec.belt_pair[1]) if spec.belt_pair else None
    ratio = float(res.belt_ratio[el]) if el is not None and res.belt_driver[el] >= 0 else 0.0
    present = tuple(n for n, on in (("coulomb_friction", np.any(res.friction > 0)),
                                    ("viscous_damping", np.any(res.joint_damping > 0)),
                                    ("armature", np.any(res.armature > 0)),
                                    ("torque_limit", True),
                                    ("belt_coupling", ratio != 0.0)) if on)
    return Nominal("project" if groups is None else "groups", res.friction.astype(float),
                   res.joint_damping.astype(float), res.armature.astype(float), res.tau_lim.astype(float), ratio,
                   present, sat=res.tau_sat.astype(float), omega_lim=res.omega_lim.astype(float),
                   kp=res.kp.astype(float), kd=res.kd.astype(float))


def null_params(n_worlds: int, n_joints: int) -> dict[str, np.ndarray]:
    """Parameters that add nothing to the nominal model."""
    p = {k: np.zeros((n_worlds, n_joints)) for k in JOINT_PARAMS}
    p["limit"][:] = np.inf
    p["kp_scale"][:] = 1.0
    p["kd_scale"][:] = 1.0
    p["ratio"] = np.full(n_worlds, np.nan)  # nan: keep the nominal's ratio
    p["mass"] = np.zeros(n_worlds)
    return p


def stack_params(plist: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Concatenate per-world parameter dicts along the world axis."""
    return {k: np.concatenate([p[k] for p in plist], axis=0) for k in plist[0]}


def repeat_params(p: dict[str, np.ndarray], reps: int) -> dict[str, np.ndarray]:
    """Each world's parameters repeated ``reps`` times (world i -> worlds i*reps .. i*reps+reps-1)."""
    return {k: np.repeat(v, reps, axis=0) for k, v in p.items()}


@wp.kernel
def _drive_torque(
    q: wp.array[float],
    qd: wp.array[float],
    q_cmd: wp.array2d[float],
    qd_cmd: wp.array2d[float],
    kp: wp.array2d[float],
    kd: wp.array2d[float],
    half_width: wp.array2d[float],
    limit: wp.array2d[float],
    sat: wp.array[float],
    omega_lim: wp.array[float],
    ratio: wp.array[float],
    implicit_d: wp.array2d[float],
    n_joints: int,
    sh: int,
    el: int,
    joint_f: wp.array[float],
):
    # One thread per world: drive torques in motor coordinates, clamp, and map them to serial joint
    # torques (the elbow motor reacts on the shoulder with `ratio`). Delay is already in the commands.
    # Net effect per joint: drive torque + implicit_d*qd(now) - implicit_d*qd(end of step).
    w = wp.tid()
    base = w * n_joints
    r = ratio[w]
    for j in range(n_joints):
        rj = float(0.0)
        drv_e = float(0.0)
        drv_ed = float(0.0)
        drv_om = float(0.0)
        if j == el and sh >= 0:
            rj = r
            drv_e = q_cmd[w, sh] - q[base + sh]
            drv_ed = qd_cmd[w, sh] - qd[base + sh]
            drv_om = qd[base + sh]
        # the project's motor law (belt coordinate, PD, DC-motor torque-speed clip; sat = inf for a constant
        # clamp at the limit) with backlash as a dead zone of the position error: no spring torque in the play
        tau, om = motor_torque(q_cmd[w, j] - q[base + j], qd_cmd[w, j] - qd[base + j], qd[base + j], drv_e, drv_ed,
                               drv_om, rj, half_width[w, j], kp[w, j], kd[w, j], sat[j], limit[w, j], omega_lim[j])
        joint_f[base + j] = tau
    if sh >= 0 and el >= 0:
        joint_f[base + sh] = joint_f[base + sh] + r * joint_f[base + el]
    # the diagonal of the drive damping is also written into joint_damping, which MuJoCo integrates
    # implicitly (stable at any kd); add it back here so the explicit sum is the exact drive torque
    for j in range(n_joints):
        joint_f[base + j] = joint_f[base + j] + implicit_d[w, j] * qd[base + j]


@dataclass
class ReplayResult:
    q: np.ndarray  # (N, S, J) measured-frame positions at samples 1..S after the window start
    qd: np.ndarray


@dataclass
class BatchedReplay:
    """``n_worlds`` arms in one Newton model; ``run`` replays commands from given initial states."""

    spec: RobotSpec
    nominal: Nominal
    n_worlds: int
    dt: float  # sample period of the recording [s]
    device: str | None = None
    substeps: int | None = None
    _built: bool = field(default=False, init=False, repr=False)

    def __post_init__(self):
        import newton

        self.device = self.device or str(wp.get_device())
        tb = newton.ModelBuilder()
        tb.add_mjcf(self.spec.mjcf)
        b = newton.ModelBuilder()
        b.replicate(tb, self.n_worlds)
        self.model = b.finalize(device=self.device)
        self.J = len(self.spec.joint_names)
        if self.model.joint_dof_count != self.n_worlds * self.J:
            raise ConfigError(f"robot: {self.spec.mjcf} has {self.model.joint_dof_count // self.n_worlds} DOFs, "
                              f"expected {self.J}")
        labels = [lab.split("/")[-1] for lab in self.model.joint_label]
        dof_names = [n for n, t in zip(labels, self.model.joint_type.numpy()) if t == int(newton.JointType.REVOLUTE)]
        if tuple(dof_names[: self.J]) != self.spec.joint_names:
            raise ConfigError(f"robot: joint order {dof_names[:self.J]} differs from {list(self.spec.joint_names)}")
        bodies = [lab.split("/")[-1] for lab in self.model.body_label]
        if self.spec.payload_body not in bodies:
            raise ConfigError(f"robot: payload body {self.spec.payload_body!r} not found in {self.spec.mjcf}")
        nb = self.model.body_count // self.n_worlds
        self._payload_idx = np.arange(self.n_worlds) * nb + bodies.index(self.spec.payload_body)
        self._body_mass0 = self.model.body_mass.numpy().copy()
        self._body_inertia0 = self.model.body_inertia.numpy().copy()
        names = self.spec.joint_names
        self._sh, self._el = (names.index(self.spec.belt_pair[0]), names.index(self.spec.belt_pair[1])) \
            if self.spec.belt_pair else (-1, -1)
        if self.substeps is None:
            self.substeps = choose_substeps(self.spec, self.dt)
        self.sim_dt = self.dt / self.substeps
        self.solver = newton.solvers.SolverMuJoCo(self.model, disable_contacts=True)
        self.state0, self.state1 = self.model.state(), self.model.state()
        self.control = self.model.control()
        self._newton = newton
        d = self.device
        N, J = self.n_worlds, self.J
        self._wp = {k: wp.zeros((N, J), dtype=float, device=d) for k in
                    ("kp", "kd", "half_width", "limit", "implicit_d")}
        self._ratio = wp.zeros(N, dtype=float, device=d)
        nom = self.nominal
        big = np.full(J, 1e9, np.float32)
        self._sat = wp.array(big if nom.sat is None else nom.sat.astype(np.float32), device=d)
        self._omega_lim = wp.array(big if nom.omega_lim is None else nom.omega_lim.astype(np.float32), device=d)

    # -- parameters ------------------------------------------------------------------------------
    def set_params(self, params: dict[str, np.ndarray], kp: np.ndarray, kd: np.ndarray) -> None:
        """Write per-world effect parameters (on top of the nominal) into the model and kernel inputs."""
        N, J, nom = self.n_worlds, self.J, self.nominal
        for k in JOINT_PARAMS:
            if params[k].shape != (N, J):
                raise ConfigError(f"params.{k}: expected shape {(N, J)}, got {params[k].shape}")
        m = self.model
        kd_w = kd[None, :] * params["kd_scale"]
        ratio = np.where(np.isnan(params["ratio"]), nom.ratio, params["ratio"])
        implicit_d = kd_w.copy()
        if self._sh >= 0:
            implicit_d[:, self._sh] += ratio**2 * kd_w[:, self._el]  # elbow motor damping seen by the shoulder
        implicit_d = np.maximum(implicit_d, 0.0)
        m.joint_friction.assign((nom.friction + np.maximum(params["friction"], 0.0)).reshape(-1).astype(np.float32))
        damp = nom.damping + np.maximum(params["damping"], 0.0) + implicit_d
        m.joint_damping.assign(damp.reshape(-1).astype(np.float32))
        m.joint_armature.assign((nom.armature + np.maximum(params["armature"], 0.0)).reshape(-1).astype(np.float32))
        mass = self._body_mass0.copy()
        mass[self._payload_idx] += np.maximum(params["mass"], 0.0)
        m.body_mass.assign(mass.astype(np.float32))
        inv = np.where(mass > 0, 1.0 / np.maximum(mass, 1e-12), 0.0)
        m.body_inv_mass.assign(inv.astype(np.float32))
        self.solver.notify_model_changed(self._newton.ModelFlags.JOINT_DOF_PROPERTIES
                                         | self._newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self._wp["kp"].assign(f32(kp[None, :] * params["kp_scale"]))
        self._wp["kd"].assign(f32(kd_w))
        self._wp["implicit_d"].assign(f32(implicit_d))
        self._wp["half_width"].assign(f32(0.5 * np.maximum(params["width"], 0.0)))
        lim = np.minimum(nom.limit[None, :], np.where(params["limit"] > 0, params["limit"], np.inf))
        self._wp["limit"].assign(f32(np.minimum(lim, 1e9)))
        self._ratio.assign(f32(ratio))
        self._params = params

    # -- replay ----------------------------------------------------------------------------------
    def substep_commands(self, t: np.ndarray, q_cmd: np.ndarray, qd_cmd: np.ndarray, k0: np.ndarray,
                         n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Held commands as the drive sees them over every substep of every world's window, (N, S*sub, J).

        Actuation delay shifts the command stream: the drive holds the latest sample of q_cmd that was
        sent at or before t - delay (zero-order hold, before the first sample the first one). A substep in
        which the delayed command switches gets the time average of the old and new command over the
        substep, so the replay is continuous in the delay (not quantised to the substep).
        """
        N, J, sub = self.n_worlds, self.J, self.substeps
        h = self.sim_dt
        ts = t[k0][:, None] + np.arange(n_samples * sub)[None, :] * h  # (N, S*sub)
        delay = np.clip(self._params["delay"], 0.0, MAX_DELAY)  # (N, J)
        ta = ts[:, :, None] - delay[:, None, :]  # substep start, in command time
        eps = 1e-6 * h  # guard against round-off at sample edges
        i0 = np.clip(np.searchsorted(t, (ta + eps).reshape(-1), side="right") - 1, 0, len(t) - 1).reshape(ta.shape)
        i1 = np.clip(np.searchsorted(t, (ta + h - eps).reshape(-1), side="right") - 1, 0, len(t) - 1).reshape(ta.shape)
        frac = np.where(i1 > i0, np.clip((ta + h - t[i1]) / h, 0.0, 1.0), 0.0)
        cols = np.broadcast_to(np.arange(J), i0.shape)
        qc = (1 - frac) * q_cmd[i0, cols] + frac * q_cmd[i1, cols]
        qdc = (1 - frac) * qd_cmd[i0, cols] + frac * qd_cmd[i1, cols]
        return qc, qdc

    def run(self, t: np.ndarray, q_cmd: np.ndarray, qd_cmd: np.ndarray, k0: np.ndarray, n_samples: int,
            q0: np.ndarray, qd0: np.ndarray) -> ReplayResult:
        """Replay ``n_samples`` samples of the recording's commands from measured initial states.

        t (T,), q_cmd/qd_cmd (T, J): the whole recording's command stream; k0 (N,): each world's window
        start sample; q0, qd0 (N, J): measured state there. Returns the measured-frame trajectory at
        samples k0+1 .. k0+n_samples.
        """
        N, J, S = self.n_worlds, self.J, n_samples
        off = self._params["offset"]
        newton = self._newton
        # encoder offset: the logged position is physical + offset; the drive acts on the physical one
        self.state0.joint_q.assign((q0 - off).reshape(-1).astype(np.float32))
        self.state0.joint_qd.assign(qd0.reshape(-1).astype(np.float32))
        newton.eval_fk(self.model, self.state0.joint_q, self.state0.joint_qd, self.state0)
        qc, qdc = self.substep_commands(t, q_cmd, qd_cmd, np.asarray(k0), S)
        qc_all = wp.array(np.ascontiguousarray(qc.transpose(1, 0, 2), dtype=np.float32), device=self.device)
        qdc_all = wp.array(np.ascontiguousarray(qdc.transpose(1, 0, 2), dtype=np.float32), device=self.device)
        out_q = wp.zeros((S, N * J), dtype=float, device=self.device)
        out_qd = wp.zeros((S, N * J), dtype=float, device=self.device)
        w = self._wp
        i = 0
        for k in range(S):
            for _ in range(self.substeps):
                wp.launch(_drive_torque, dim=N, device=self.device, inputs=[
                    self.state0.joint_q, self.state0.joint_qd, qc_all[i], qdc_all[i], w["kp"], w["kd"],
                    w["half_width"], w["limit"], self._sat, self._omega_lim, self._ratio, w["implicit_d"], J, self._sh, self._el, self.control.joint_f])
                self.solver.step(self.state0, self.state1, self.control, None, self.sim_dt)
                self.state0, self.state1 = self.state1, self.state0
                i += 1
            wp.copy(out_q[k], self.state0.joint_q)
            wp.copy(out_qd[k], self.state0.joint_qd)
        q = out_q.numpy().reshape(S, N, J).transpose(1, 0, 2) + off[:, None, :]
        qd = out_qd.numpy().reshape(S, N, J).transpose(1, 0, 2)
        return ReplayResult(q.astype(np.float64), qd.astype(np.float64))


def choose_substeps(spec: RobotSpec, dt: float, poses: np.ndarray | None = None, max_sub: int = 8) -> int:
    """Substeps per sample so the explicit PD stiffness stays accurate: ω·h ≤ 0.25 (0.8 is stable
    but leaves a discretisation error that a fitted damping would absorb in null cases).

    ω² is the largest generalized eigenvalue of (Kp, M(q)) over a few poses (MuJoCo mass matrix);
    coupled modes such as coaxial forearm/wrist joints are much stiffer than any single joint.
    Drive damping is integrated implicitly (see ``_drive_torque``), so kd does not limit the step.
    """
    import mujoco

    try:
        mj = mujoco.MjModel.from_xml_path(spec.mjcf)
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises plain ValueError/Exception on parse errors
        raise ConfigError(f"robot: cannot load {spec.mjcf}: {exc}") from None
    data = mujoco.MjData(mj)
    poses = np.zeros((1, mj.nv)) if poses is None else np.atleast_2d(poses)
    kp_half = np.sqrt(np.maximum(spec.kp, 0.0))
    omega2 = 0.0
    for q in poses:
        data.qpos[:] = q
        mujoco.mj_forward(mj, data)
        m_full = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, data, m_full)
        a = kp_half[:, None] * np.linalg.inv(m_full) * kp_half[None, :]  # K^½ M⁻¹ K^½, symmetric
        omega2 = max(omega2, float(np.linalg.eigvalsh(a).max()))
    h_max = 0.25 / np.sqrt(max(omega2, 1e-12))
    return int(np.clip(np.ceil(dt / h_max), 1, max_sub))


def with_gains(spec: RobotSpec, kp: np.ndarray | None, kd: np.ndarray | None) -> RobotSpec:
    """The spec with the recording's gains (used for the substep choice)."""
    return dataclasses.replace(spec, kp=spec.kp if kp is None else np.asarray(kp, float),
                               kd=spec.kd if kd is None else np.asarray(kd, float))


def check_finite(name: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: contains NaN or inf")
