"""The independent truth simulator (``conceal --engine independent``).

It shares only the robot description and the written effect definitions (docs/sysid.md) with the
diagnosis replay. MuJoCo (C) is used for the rigid-body terms alone (mass matrix and bias forces, with its
own armature, damping, friction and constraints switched off); the integrator and every effect are this
module's own:

* semi-implicit Euler at 8 kHz: the drive's velocity feedback and the viscous damping are implicit
  (linearised, the clamped motors excluded), PD stiffness, Coriolis and gravity explicit;
* Coulomb friction hard (exact stiction), solved each step as the velocity that minimises
  ½ vᵀA v − bᵀv + h Σ F|v| by an active set of stuck and slipping joints (MuJoCo's frictionloss, used by
  the replay, is a soft constraint);
* armature added to the joint-space mass matrix; viscous damping, backlash (dead zone of the motor position
  error), torque limit and DC-motor clamp, belt coupling, gain scales, transport delay of the 100 Hz command
  stream and the encoder offset computed here;
* sensors: encoder noise (25 µrad) and quantisation (2^18 counts per turn), velocity noise 3 mrad/s.
"""

from __future__ import annotations

import numpy as np

from legged_badminton.sysid.sim import Nominal, RobotSpec

RATE = 8000.0  # [Hz] integration rate
Q_NOISE = 2.5e-5  # [rad]
Q_COUNTS = 2**18  # encoder counts per turn
QD_NOISE = 3e-3  # [rad/s]


class IndependentTruth:
    def __init__(self, spec: RobotSpec, effects: dict[str, dict], rate: float = RATE, base: Nominal | None = None):
        import mujoco

        self.mj = mujoco
        self.m = mujoco.MjModel.from_xml_path(spec.mjcf)
        m = self.m
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT | mujoco.mjtDisableBit.mjDSBL_CONTACT
        m.dof_armature[:] = 0.0
        m.dof_damping[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        self.d = mujoco.MjData(m)
        self.rate = rate
        J = len(spec.joint_names)
        self.J = J
        p = {"friction": np.zeros(J), "damping": np.zeros(J), "armature": np.zeros(J), "delay": np.zeros(J),
             "width": np.zeros(J), "limit": np.full(J, np.inf), "ratio": 0.0, "mass": 0.0,
             "kp_scale": np.ones(J), "kd_scale": np.ones(J), "offset": np.zeros(J)}
        self.sat, self.omega_lim = np.full(J, np.inf), np.full(J, np.inf)
        if base is not None:
            p["ratio"] = float(base.ratio)
            p["limit"] = np.asarray(base.limit, float).copy()
            p["friction"], p["damping"], p["armature"] = (np.asarray(base.friction, float).copy(),
                                                          np.asarray(base.damping, float).copy(),
                                                          np.asarray(base.armature, float).copy())
            if base.sat is not None:
                self.sat, self.omega_lim = np.asarray(base.sat, float), np.asarray(base.omega_lim, float)
        for params in effects.values():  # documented rules: friction/damping/armature add, a limit takes the
            for k, v in params.items():  # minimum, everything else replaces
                val = np.asarray(v, dtype=float) if np.ndim(v) else float(v)
                if k == "limit":
                    p[k] = np.minimum(p[k], val)
                elif k in ("friction", "damping", "armature"):
                    p[k] = p[k] + val
                else:
                    p[k] = val
        self.p = p
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, spec.payload_body)
        m.body_mass[bid] += p["mass"]  # a point mass at the racket's centre of mass
        names = spec.joint_names
        self.sh, self.el = (names.index(spec.belt_pair[0]), names.index(spec.belt_pair[1])) \
            if spec.belt_pair else (-1, -1)
        # motor coordinates u = T q: the belt-driven elbow's motor turns with q_el + ratio * q_sh
        self.T = np.eye(J)
        if self.sh >= 0:
            self.T[self.el, self.sh] = p["ratio"]

    def _drive(self, q, v, qc, qdc, kp, kd):
        """Serial joint torque of the drives and the motor damping that is still linear (unclamped motors)."""
        p, T = self.p, self.T
        if self._belt:
            e, ed, om = T @ (qc - q), T @ (qdc - v), T @ v
        else:
            e, ed, om = qc - q, qdc - v, v
        if self._play:
            e = np.sign(e) * np.maximum(np.abs(e) - self._half, 0.0)
        tau = self._kp * e + self._kd * ed
        if self._dc:
            hi = np.minimum(np.maximum(self.sat * (1 - om / self.omega_lim), 0.0), p["limit"])
            lo = np.maximum(np.minimum(self.sat * (-1 - om / self.omega_lim), 0.0), -p["limit"])
        else:
            hi, lo = self._lim, -self._lim
        free = (tau < hi) & (tau > lo)
        tau = np.minimum(np.maximum(tau, lo), hi)
        kdm = np.where(free, self._kd, 0.0)
        if self._belt:
            return T.T @ tau, T.T @ (kdm[:, None] * T)
        return tau, np.diag(kdm)

    def _velocity(self, A, b, F, v0):
        """argmin ½ vᵀAv − bᵀv + Σ F|v| (A SPD, the implicit Euler step with hard Coulomb friction F ≥ 0).

        Active set, warm-started from the previous step's stick/slip state: stuck joints hold v = 0 while the
        torque needed stays within ±F, slipping joints feel −F·sign(v); a violated condition flips that joint
        and the linear system is solved again. Coordinate descent (soft thresholding) if that cycles."""
        if not np.any(F > 0):
            return np.linalg.solve(A, b)
        stick = (F > 0) & (np.abs(v0) < 1e-9)
        sgn = np.sign(v0)
        for _ in range(12):
            free = ~stick
            rhs = b - np.where(free, F * sgn, 0.0)
            v = np.zeros_like(b)
            if free.all():
                v = np.linalg.solve(A, rhs)
            elif free.any():
                v[free] = np.linalg.solve(A[free][:, free], rhs[free])
            need = b - A @ v  # torque the stuck joints must get from friction
            flip_stick = stick & (np.abs(need) > F * (1 + 1e-9))
            flip_slip = free & (F > 0) & (v * sgn <= 0)
            if not flip_stick.any() and not flip_slip.any():
                return v
            sgn = np.where(flip_stick, np.sign(need), sgn)
            stick = (stick & ~flip_stick) | flip_slip
        return self._descent(A, b, F, v0)

    @staticmethod
    def _descent(A, b, F, v0):
        x = v0.copy()
        for _ in range(500):
            delta = 0.0
            for i in range(len(b)):
                z = b[i] - A[i] @ x + A[i, i] * x[i]
                new = np.sign(z) * max(abs(z) - F[i], 0.0) / A[i, i]
                delta = max(delta, abs(new - x[i]))
                x[i] = new
            if delta < 1e-13:
                break
        return x

    def run(self, t: np.ndarray, q_cmd: np.ndarray, qd_cmd: np.ndarray, kp: np.ndarray, kd: np.ndarray,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Simulate from rest at the first command (no settling: the start-up sag is in the log); returns the
        logged q, qd (offset, noise, quantisation) and the drive torque at the sample times."""
        mj, m, d, p = self.mj, self.m, self.d, self.p
        J = self.J
        self._kp, self._kd = kp * p["kp_scale"], kd * p["kd_scale"]
        self._half = 0.5 * p["width"]
        self._play = bool(np.any(self._half > 0))
        self._belt = self.sh >= 0 and p["ratio"] != 0.0
        self._dc = bool(np.any(np.isfinite(self.sat)))
        self._lim = np.minimum(p["limit"], 1e12)
        dts = float(t[1] - t[0])
        n_sub = max(int(round(dts * self.rate)), 1)
        h = dts / n_sub
        q, v = q_cmd[0].astype(float).copy(), np.zeros(J)
        M = np.zeros((J, J))
        c = np.zeros(J)
        Dv = np.diag(p["damping"])
        arm = np.diag(p["armature"])
        cols = np.arange(J)
        T = len(t)
        out_q, out_qd, out_tau = np.zeros((T, J)), np.zeros((T, J)), np.zeros((T, J))
        # the drive holds the latest command sent at or before t - delay: the command index of every step
        steps = np.arange(T * n_sub) * h
        idx = np.clip(np.floor((steps[:, None] - p["delay"][None, :]) / dts + 1e-6).astype(int), 0, T - 1)
        qc_all, qdc_all = q_cmd[idx, cols], qd_cmd[idx, cols]
        F = h * p["friction"]
        i = 0
        for k in range(T):
            out_q[k], out_qd[k] = q, v
            for s in range(n_sub):
                tau, B = self._drive(q, v, qc_all[i], qdc_all[i], kp, kd)
                i += 1
                if s == 0:
                    out_tau[k] = tau
                d.qpos[:], d.qvel[:] = q, v
                mj.mj_fwdPosition(m, d)
                mj.mj_comVel(m, d)  # body velocities at v: mj_rne's Coriolis terms read them
                mj.mj_fullM(m, d, M)
                mj.mj_rne(m, d, 0, c)  # Coriolis + gravity at (q, v)
                Mt = M + arm
                A = Mt + h * (B + Dv)
                b = Mt @ v + h * (tau + B @ v - c)
                v = self._velocity(A, b, F, v)
                q = q + h * v
        quantum = 2 * np.pi / Q_COUNTS
        q_log = np.round((out_q + p["offset"] + rng.normal(0, Q_NOISE, out_q.shape)) / quantum) * quantum
        return q_log, out_qd + rng.normal(0, QD_NOISE, out_qd.shape), out_tau
