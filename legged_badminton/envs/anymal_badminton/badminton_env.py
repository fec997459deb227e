"""anymal_badminton: intercept shuttlecocks seen through the simulated stereo camera (the paper's training setup).

On top of anymal_reach's swing mechanics: every swing target is a shuttle trajectory from the pre-sampled pool,
padded and translated so it descends through the commanded swing height at the commanded swing time, over a point
in front of the robot. Each control step the shared perception stack (``legged_badminton.perception``: camera FOV,
regressed noise model, the deployment EKF, the linearised interception of the supplement) turns the true shuttle
into what the robot would perceive. The policy's swing command is the *estimated* interception point (held while
the shuttle is out of view, as on hardware); the swing reward scores the racket against the *true* interception, and
a dense perception-error reward rewards keeping the estimate accurate, so active perception can emerge.
"""

from __future__ import annotations

import torch

from legged_badminton.envs.anymal_reach.reach_env import ReachEnv
from legged_badminton.errors import ConfigError
from legged_badminton.perception import CameraConfig, SimulatedPerception, TrajectoryPool, TrajectoryPoolConfig
from legged_badminton.perception.geometry import matrix_to_quat
from legged_badminton.utils.math import quat_mul, quat_rotate_inv, yaw_from_quat

# optical frame (x right, y down, z forward) expressed in the robot's camera-site frame (x forward, y left, z up)
_SITE_TO_OPTICAL = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class BadmintonEnv(ReachEnv):
    # the trajectory pool and the filter resets work on index lists (host reads): eager stages
    compile_safe = False

    def _build_buffers(self) -> None:
        super()._build_buffers()
        n, dev, t = self.num_envs, self.device, self.cfg.task
        gen = torch.Generator(device=dev)
        gen.manual_seed(self.cfg.seed + 12345)
        self.pool = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=t["pool_size"], dt=self.dt), gen,
                                            device=dev)
        body, tf = self._sites_t["camera"]
        if body != self.base_body:
            raise ConfigError(f"robot.camera_site: expected a site on the base body "
                              f"{self.body_names[self.base_body]!r}, got one on {self.body_names[body]!r}")
        mount_q = quat_mul(tf[3:7].cpu(), matrix_to_quat(_SITE_TO_OPTICAL))
        cam = CameraConfig(mount_pos=tuple(tf[:3].tolist()), mount_quat=tuple(mount_q.tolist()),
                           hfov_deg=t["camera_hfov_deg"], vfov_deg=t["camera_vfov_deg"])
        compile_opt = t.get("perception_compile", "auto")
        if compile_opt not in ("auto", True, False):
            raise ConfigError(f"env.task.perception_compile: expected 'auto', True or False, got {compile_opt!r}")
        self.perception_compiled = torch.device(dev).type == "cuda" if compile_opt == "auto" else compile_opt
        self.perception = SimulatedPerception(n, device=dev, camera=cam, compile=self.perception_compiled)
        self.track = self.pool.align(torch.zeros(n, dtype=torch.long, device=dev),
                                     torch.full((n,), 1.5, device=dev), torch.full((n,), 1e6, device=dev))
        self.est_intercept_w = torch.zeros(n, 3, device=dev)
        self.est_valid = torch.zeros(n, dtype=torch.bool, device=dev)
        self.est_time = torch.full((n,), -1e9, device=dev)
        self.shuttle_pos_w = torch.zeros(n, 3, device=dev)
        self.shuttle_vel_w = torch.zeros(n, 3, device=dev)
        self.shuttle_cam_meas = torch.zeros(n, 3, device=dev)
        self.detected = torch.zeros(n, dtype=torch.bool, device=dev)
        self.in_fov = torch.zeros(n, dtype=torch.bool, device=dev)
        self._gen = gen

    @property
    def sim_time(self) -> float:
        """A clock that never goes back (the EKF needs increasing time; episode time restarts on reset)."""
        return self.common_step_counter * self.dt

    def _sample_targets(self, mask: torch.Tensor, rng) -> None:
        """Reach target + swing time as in anymal_reach, then a shuttle trajectory that passes through it."""
        super()._sample_targets(mask, rng)
        if not hasattr(self, "pool"):
            return
        # the trajectory pool and the filter reset work on index lists (a host read; this task is not the
        # throughput benchmark's)
        env_ids = mask.nonzero(as_tuple=False).flatten()
        if len(env_ids) == 0:
            return
        height = self.target_pos_w[env_ids, 2]
        idx = self.pool.sample_for_height(height, self._gen)
        swing_t = self.sim_time + (self.swing_step[env_ids] - self.episode_length_buf[env_ids]).float() * self.dt
        nat = self.pool.align(idx, height, swing_t)
        # translate so that the descending crossing happens over the commanded target point
        offset = self.target_pos_w[env_ids, :2] - nat.intercept[:, :2]
        tr = self.pool.align(idx, height, swing_t, xy_offset=offset)
        for name in ("idx", "t_launch", "offset", "t_swing", "intercept", "intercept_vel"):
            getattr(self.track, name)[env_ids] = getattr(tr, name)
        self.target_pos_w[env_ids] = tr.intercept  # the true interception point (equals the commanded point)
        self.perception.reset(env_ids)
        self.est_valid[env_ids] = False

    def _task_reset(self, mask: torch.Tensor, rng) -> None:
        super()._task_reset(mask, rng)
        self.est_valid.masked_fill_(mask, False)

    def _task_post_physics(self, rng) -> None:
        now = self.sim_time
        p, v, flying = self.pool.lookup(self.track, torch.full((self.num_envs,), now, device=self.device))
        flying &= self.has_target
        self.shuttle_pos_w, self.shuttle_vel_w = p, v
        out = self.perception.step(torch.full((self.num_envs,), now, device=self.device), p, v, flying,
                                   self.base_pos, self.base_quat, self.base_lin_vel_w, self.base_ang_vel_w, self._gen)
        self.detected, self.in_fov, self.shuttle_cam_meas = out.detected, out.in_fov, out.p_cam_meas
        ttg = (self.track.t_swing - now).clamp_min(0)
        est = self.perception.estimated_interception(self.track.intercept, p, v, ttg, self.dt)
        fresh = out.ekf_tracking & flying
        # hold the last prediction while the shuttle is out of view, up to hold_s (paper: 2 s)
        self.est_intercept_w = torch.where(fresh.unsqueeze(-1), est, self.est_intercept_w)
        self.est_time = torch.where(fresh, torch.full_like(self.est_time, now), self.est_time)
        self.est_valid = (self.est_valid | fresh) & (now - self.est_time <= self.cfg.task["hold_s"]) & self.has_target
        super()._task_post_physics(rng)

    def _task_log(self, stats) -> None:
        super()._task_log(stats)
        stats.add_mean("Perception/detection_rate", self.detected, self.has_target)
        stats.add_mean("Perception/interception_error", torch.norm(self.est_intercept_w - self.target_pos_w, dim=-1),
                       self.est_valid)


# observation terms
def swing_command(env: BadmintonEnv) -> torch.Tensor:
    """Estimated interception point minus the sweet spot, base frame; zero until perception produced a command."""
    rel = quat_rotate_inv(env.base_quat, env.est_intercept_w - env.ee_pos_w)
    return rel * env.est_valid.unsqueeze(-1)


def command_valid(env: BadmintonEnv) -> torch.Tensor:
    return env.est_valid.float().unsqueeze(-1)


def shuttle_in_camera(env: BadmintonEnv) -> torch.Tensor:
    """Measured shuttle position in the camera frame (zero where not detected) and the detection flag."""
    return torch.cat([env.shuttle_cam_meas, env.detected.float().unsqueeze(-1)], dim=-1)


def heading(env: BadmintonEnv) -> torch.Tensor:
    yaw = yaw_from_quat(env.base_quat)
    return torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)


def base_pos_court(env: BadmintonEnv) -> torch.Tensor:
    return env.base_pos[:, :2] - env.env_origins[:, :2]


def perception_error_obs(env: BadmintonEnv) -> torch.Tensor:
    """Critic only: estimated minus true interception, and whether the shuttle is in the FOV."""
    err = (env.est_intercept_w - env.target_pos_w) * env.est_valid.unsqueeze(-1)
    return torch.cat([err, env.in_fov.float().unsqueeze(-1)], dim=-1)


# reward terms
def perception_error(env: BadmintonEnv) -> torch.Tensor:
    """1 / (1 + ||p_i - p*_i||) while a shuttle is on its way (dense), zero without an estimate."""
    err = torch.norm(env.est_intercept_w - env.target_pos_w, dim=-1)
    return env.est_valid.float() / (1.0 + err)


def face_the_net(env: BadmintonEnv) -> torch.Tensor:
    """cos(yaw): the net is along +x of the court."""
    return torch.cos(yaw_from_quat(env.base_quat))

