"""Generic observation and reward term functions: ``func(env, **params) -> Tensor(num_envs, ...)``."""

from __future__ import annotations

import torch

from legged_badminton.utils.math import quat_rotate_inv, yaw_from_quat


# ------------------------------------------------------------------------------------------------ observations
def base_lin_vel(env) -> torch.Tensor:
    return env.base_lin_vel


def base_ang_vel(env) -> torch.Tensor:
    return env.base_ang_vel


def projected_gravity(env) -> torch.Tensor:
    return env.projected_gravity


def joint_pos_rel(env) -> torch.Tensor:
    return env.joint_pos - env.default_joint_pos


def joint_vel(env) -> torch.Tensor:
    return env.joint_vel


def last_action(env) -> torch.Tensor:
    return env.actions


def base_height(env) -> torch.Tensor:
    return (env.base_pos[:, 2] - env.terrain_height(env.base_pos[:, :2])).unsqueeze(-1)


def ee_pos_base(env) -> torch.Tensor:
    """Sweet-spot position relative to the base, in the base frame."""
    return quat_rotate_inv(env.base_quat, env.ee_pos_w - env.base_pos)


def ee_vel_base(env) -> torch.Tensor:
    return quat_rotate_inv(env.base_quat, env.ee_vel_w)


def domain_rand_params(env) -> torch.Tensor:
    return torch.stack([env.friction_coeffs, env.added_base_mass], dim=-1)


def arm_current(env) -> torch.Tensor:
    return env.arm_current.unsqueeze(-1)


# ------------------------------------------------------------------------------------------------ rewards
def torques_l2(env) -> torch.Tensor:
    return torch.sum(env.torques**2, dim=1)


def joint_acc_l2(env) -> torch.Tensor:
    return torch.sum(((env.joint_vel - env.last_joint_vel) / env.dt) ** 2, dim=1)


def action_rate_l2(env) -> torch.Tensor:
    return torch.sum((env.actions - env.last_actions) ** 2, dim=1)


def collision(env) -> torch.Tensor:
    """Number of penalized bodies' probe points touching the floor."""
    return env.probe_contacts("penalized")


def joint_pos_limits(env) -> torch.Tensor:
    lo, hi = env.soft_joint_limits[:, 0], env.soft_joint_limits[:, 1]
    return torch.sum((lo - env.joint_pos).clamp(min=0) + (env.joint_pos - hi).clamp(min=0), dim=1)


def motor_torques(env) -> torch.Tensor:
    """Motor-space torques (num_envs, A) of the last substep: what the actuator's effort limit bounds. Equal to
    ``env.torques`` (joint space) except on a belt's driver joint, which also carries ratio x the belt motor's."""
    return env.actuator.tau_motor


def motor_vel(env) -> torch.Tensor:
    """Motor-space speeds (num_envs, A) of the current joint speeds: what the actuator's velocity limit bounds.
    Equal to ``env.joint_vel`` except on a belt-driven joint (qd_driven + ratio x qd_driver)."""
    return env.actuator.motor_velocity(env.joint_vel)


def joint_torque_limits(env, soft_ratio: float = 0.9) -> torch.Tensor:
    """Motor torque above ``soft_ratio`` x the effort limit (a soft constraint, as in the paper), in motor space:
    the limit is the motor's, and the belt-driven elbow's motor torque also acts on the shoulder joint, so the
    shoulder joint legally carries more than one motor's limit. Legs (no belt): the joint torques, unchanged."""
    return torch.sum((motor_torques(env).abs() - soft_ratio * env.actuator.effort_limit).clamp(min=0), dim=1)


def termination(env) -> torch.Tensor:
    return env.terminated.float()


def base_orientation_l2(env) -> torch.Tensor:
    return torch.sum(env.projected_gravity[:, :2] ** 2, dim=1)


def joint_vel_limits(env, soft_ratio: float = 0.9) -> torch.Tensor:
    """Motor speed above ``soft_ratio`` x the velocity limit (a soft constraint, as the paper treats velocity
    limits), in motor space: the limit is the motor's (the DC-motor law clips with it), and the belt-driven elbow's
    motor turns at elbow + ratio x shoulder joint speed. Legs (no belt): the joint speeds, unchanged."""
    return torch.sum((motor_vel(env).abs() - soft_ratio * env.actuator.velocity_limit).clamp(min=0), dim=1)


def link_z_acc_l2(env, bodies: list[str] | None = None) -> torch.Tensor:
    """The paper's impact term: sum over links of the squared vertical acceleration (finite difference over the
    control step); ``bodies``: name patterns of the links (None: all)."""
    acc = (env.body_qd[:, :, 2] - env.last_body_vel_z) / env.dt
    if bodies is not None:
        acc = acc[:, env.body_indices(tuple(bodies), "rewards.impact.params.bodies")]
    return torch.sum(acc**2, dim=1)


# ------------------------------------------------------------------------------------------------ court frame
def heading(env) -> torch.Tensor:
    """The robot's heading in the court frame (cos yaw, sin yaw); the court frame has the world's axes."""
    yaw = yaw_from_quat(env.base_quat)
    return torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)


def base_pos_court(env) -> torch.Tensor:
    """Base position (x, y) in the court frame (origin at the env origin)."""
    return env.base_pos[:, :2] - env.env_origins[:, :2]


def actuator_rand_params(env) -> torch.Tensor:
    """The drawn actuator-dynamics scales (domain randomization), critic only."""
    return env.actuator_rand_params
