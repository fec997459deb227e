"""The legged environment: N Newton worlds of one robot on an uneven floor, stepped by SolverMuJoCo (mujoco_warp).

A step reads top to bottom (legged_gym's shape):
    actions -> joint targets -> ``decimation`` x (actuator torques + physics substep)   [one CUDA graph on GPU]
    -> refresh derived state -> pushes -> task update -> terminations -> rewards -> constraint costs
    -> reset of finished envs -> observations.
It implements rsl-rl 5.5.1's VecEnv (observation groups ``policy``/``critic``, ``extras["time_outs"]``,
per-term episode sums in ``extras["episode"]``, constraint costs in ``extras["costs"]``).

A task is configuration, not a subclass: its command terms (``cfg.commands``: what the robot is told, e.g. swing
targets and shuttles; ``envs/base/commands.py``), observation, reward and constraint terms. Terms read commands through
``env.command(name)``.

Construction is host work in small modules beside this one: the robot of one world (``robot.py``), the terrain
(``terrain.py``), the worlds on it (``scene.py``), the per-world domain randomization (``domain_rand.py``).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

import newton
from legged_badminton.actuators import ActuatorModel
from legged_badminton.envs.base import domain_rand, mdp
from legged_badminton.envs.base.commands import CommandManager
from legged_badminton.envs.base.compile import compile_stages, mark_static
from legged_badminton.envs.base.config import EnvCfg, resolve_compile_mode
from legged_badminton.envs.base.robot import as_slice, bodies_matching, load_robot
from legged_badminton.envs.base.scene import build_worlds, grid_origins, terrain_size
from legged_badminton.envs.base.terrain import bilinear_height, make_terrain_heights
from legged_badminton.errors import ConfigError
from legged_badminton.utils.math import quat_from_yaw, quat_mul, quat_rotate, quat_rotate_inv
from legged_badminton.utils.random import Uniforms
from legged_badminton.utils.stats import StatBatch, StepStats


class LeggedEnv:
    """Base environment. ``cfg`` is an :class:`EnvCfg`; ``device`` is ``"cuda[:i]"`` or ``"cpu"``."""

    def __init__(self, cfg: EnvCfg, device: str = "cpu", headless: bool = True):
        cfg.validate()
        self.cfg = cfg
        self.device = device
        self.headless = headless
        self.num_envs = cfg.num_envs
        self.dt = cfg.sim.control_dt
        self.max_episode_length = int(math.ceil(cfg.episode_length_s / self.dt))
        self.torch_gen = torch.Generator(device=device)
        self.torch_gen.manual_seed(cfg.seed)
        self._np_rng = np.random.default_rng(cfg.seed)
        self._streams = None
        self._build_model()
        self._build_buffers()
        self._build_managers()
        self.command_manager = CommandManager(cfg.commands, self)
        self._build_solver()
        self._setup_compile()
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self._compute_observations()

    # ------------------------------------------------------------------------------------------------ building
    def _build_model(self) -> None:
        """The robot of one world (``robot.py``), the terrain (``terrain.py``) and N worlds of the robot on it
        (``scene.py``): ``self.model``, and the robot's names, indices and per-joint values as attributes."""
        cfg = self.cfg
        robot = load_robot(cfg.robot)
        self.has_floating_base = robot.has_floating_base
        self.joint_names = robot.joint_names
        self.num_actions = len(self.joint_names)
        self.coords_per_world, self.dofs_per_world = robot.coords_per_world, robot.dofs_per_world
        self.bodies_per_world = robot.bodies_per_world
        self._q_index, self._qd_index = robot.q_index, robot.qd_index
        self.body_names, self.body_parent, self.base_body = robot.body_names, robot.body_parent, robot.base_body
        self.default_joint_pos_np = robot.default_joint_pos
        self.actuator_groups, self.actuators_resolved = robot.actuator_groups, robot.actuators_resolved
        self.action_scale_np, self.reset_noise_np = robot.action_scale, robot.reset_noise
        self.soft_limits_np = robot.soft_limits
        self._sites, self.site_names = robot.sites, robot.site_names
        self._contact_probes = robot.contact_probes
        self.terrain_collision_shapes = robot.terrain_collision_shapes  # None: every robot shape touches the terrain
        self._robot_shape_count = robot.shape_count

        origins = grid_origins(self.num_envs, cfg.terrain.env_spacing)
        size = terrain_size(cfg, origins)
        heights = make_terrain_heights(cfg.terrain, size, np.random.default_rng(cfg.terrain.seed))
        self._terrain_np = heights
        self._terrain_res = size / (heights.shape[0] - 1)
        self._terrain_half = size / 2
        origins[:, 2] = self.terrain_height(torch.as_tensor(np.stack([origins[:, 0], origins[:, 1]], -1))).numpy()
        self.env_origins_np = origins
        self.model = build_worlds(cfg, robot.builder, origins, heights, size, robot.terrain_group, self.device)

    def body_indices(self, patterns: tuple[str, ...], field: str) -> slice | list[int]:
        """Indices of the bodies matching name patterns (cached; a slice where contiguous), for terms."""
        cache = self.__dict__.setdefault("_body_index_cache", {})
        if patterns not in cache:
            idx = bodies_matching(self.body_names, patterns, field)
            cache[patterns] = as_slice(idx) or idx
        return cache[patterns]

    def _build_buffers(self) -> None:
        dev, n, a = self.device, self.num_envs, self.num_actions
        f32 = dict(dtype=torch.float32, device=dev)
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.control = self.model.control()
        self.actuator = ActuatorModel(self.actuators_resolved, self._q_index, self._qd_index, self.coords_per_world,
                                      self.dofs_per_world, n, dev)
        self._randomize_model()
        # zero-copy torch views of the Newton state (state_0 always holds the current state after a step)
        self.joint_q_all = wp.to_torch(self.state_0.joint_q).view(n, self.coords_per_world)
        self.joint_qd_all = wp.to_torch(self.state_0.joint_qd).view(n, self.dofs_per_world)
        self.body_q = wp.to_torch(self.state_0.body_q).view(n, self.bodies_per_world, 7)
        self.body_qd = wp.to_torch(self.state_0.body_qd).view(n, self.bodies_per_world, 6)
        self._body_com = wp.to_torch(self.model.body_com).view(n, self.bodies_per_world, 3)
        self.q_index = torch.as_tensor(self._q_index, device=dev)
        self.qd_index = torch.as_tensor(self._qd_index, device=dev)
        # actuated coordinates as a slice where they are contiguous (a view: no gather per step)
        self._q_sel, self._qd_sel = as_slice(self._q_index) or self.q_index, as_slice(self._qd_index) or self.qd_index
        self.reset_noise = torch.as_tensor(self.reset_noise_np, **f32)
        self._init_offset = torch.tensor([0.0, 0.0, self.cfg.robot.init_height], **f32)
        self._quat_identity = torch.tensor([0.0, 0.0, 0.0, 1.0], **f32)
        self.stats = StepStats(dev)
        self._rand_cols: dict[str, int] = {}  # random block width per stage, learned on its first call
        self.default_joint_pos = torch.as_tensor(self.default_joint_pos_np, **f32)
        self.action_scale = torch.as_tensor(self.action_scale_np, **f32)
        self.soft_joint_limits = torch.as_tensor(self.soft_limits_np, **f32)
        self.env_origins = torch.as_tensor(self.env_origins_np, **f32)
        self._terrain = torch.as_tensor(self._terrain_np, **f32)
        self.actions = torch.zeros(n, a, **f32)
        self.last_actions = torch.zeros(n, a, **f32)
        self.last_joint_vel = torch.zeros(n, a, **f32)
        self.last_body_vel_z = torch.zeros(n, self.bodies_per_world, **f32)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.reset_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.terminated = torch.zeros(n, dtype=torch.bool, device=dev)
        self.diverged = torch.zeros(n, dtype=torch.bool, device=dev)
        # reset mask per world for the solver, + one always-False entry for Newton's global world -1; its Warp views
        # are made once (the same memory every step, as a captured graph needs)
        self._world_mask_buf = torch.zeros(n + 1, dtype=torch.bool, device=dev)
        self._wp_world_mask = wp.from_torch(self._world_mask_buf, dtype=wp.bool)
        self._wp_env_mask = wp.from_torch(self._world_mask_buf[:n], dtype=wp.bool)
        self.rew_buf = torch.zeros(n, **f32)
        self.common_step_counter = 0
        self.gravity_w = torch.tensor([0.0, 0.0, -1.0], **f32).expand(n, 3)
        self.extras: dict = {}
        for key, (bidx, pts) in self._contact_probes.items():
            setattr(self, f"_probe_{key}_body", torch.as_tensor(bidx, dtype=torch.long, device=dev))
            setattr(self, f"_probe_{key}_pts", torch.as_tensor(pts, **f32))
        self._sites_t = {k: (b, torch.as_tensor(tf, **f32)) for k, (b, tf) in self._sites.items()}
        self._build_state_views()

    def _build_state_views(self) -> None:
        """The derived state that ``_refresh`` updates: views of the Newton state (made once: the state views never
        move) and buffers for what is computed from it. Stages update persistent tensors in place (compile.py)."""
        n, f32 = self.num_envs, dict(dtype=torch.float32, device=self.device)
        # actuated coordinates: a view where contiguous, else a buffer the refresh gathers into
        self._gather_joints = not (isinstance(self._q_sel, slice) and isinstance(self._qd_sel, slice))
        self.joint_pos = self.joint_q_all[:, self._q_sel]
        self.joint_vel = self.joint_qd_all[:, self._qd_sel]
        bq, bqd = self.body_q[:, self.base_body], self.body_qd[:, self.base_body]
        self.base_pos, self.base_quat = bq[:, :3], bq[:, 3:7]
        self.base_lin_vel_w, self.base_ang_vel_w = bqd[:, :3], bqd[:, 3:6]
        self.base_lin_vel, self.base_ang_vel, self.projected_gravity = (torch.zeros(n, 3, **f32) for _ in range(3))
        self.torques = self.actuator.tau_joint
        self.arm_current = self.actuator.current
        for key in self._sites_t:
            setattr(self, f"{key}_pos_w", torch.zeros(n, 3, **f32))
            setattr(self, f"{key}_quat_w", torch.zeros(n, 4, **f32))
            setattr(self, f"{key}_vel_w", torch.zeros(n, 3, **f32))
        self._refresh()

    def _randomize_model(self) -> None:
        """Domain randomization written into the model once per world (``domain_rand.py``): robot friction, added
        base mass, actuator dynamics (friction, damping, armature into Newton's joint fields; PD gains into the
        actuator kernel). ``actuator_rand_params`` (N, k) holds the drawn actuator scales, for the critic."""
        dr, n = self.cfg.domain_rand, self.num_envs
        self.friction_coeffs = torch.ones(n, device=self.device)
        self.added_base_mass = torch.zeros(n, device=self.device)
        if dr.friction_range is not None:
            mu = domain_rand.randomize_friction(self.model, self._np_rng, dr.friction_range, n,
                                                self._robot_shape_count)
            self.friction_coeffs = torch.as_tensor(mu, device=self.device)
        if dr.added_base_mass_range is not None:
            dm = domain_rand.add_base_mass(self.model, self._np_rng, dr.added_base_mass_range, n,
                                           self.bodies_per_world, self.base_body)
            self.added_base_mass = torch.as_tensor(dm, device=self.device)
        scales, drawn = domain_rand.draw_actuator_scales(dr, self.actuator_groups, self.joint_names, self._np_rng, n)
        self.actuator.write_joint_properties(self.model,
                                             {q: scales[q] for q in ("friction", "joint_damping", "armature")})
        self.actuator.set_gain_scales(scales["stiffness"], scales["damping"])
        self.actuator_rand_params = torch.as_tensor(drawn, dtype=torch.float32, device=self.device)

    def _build_managers(self) -> None:
        self.reward_terms = {k: t for k, t in self.cfg.rewards.items() if t.weight != 0.0}
        self.episode_sums = {k: torch.zeros(self.num_envs, device=self.device) for k in self.reward_terms}
        self.constraint_manager = None
        self.costs = torch.zeros(self.num_envs, 0, device=self.device)
        if self.cfg.constraints:
            from legged_badminton.algorithms.constraints import ConstraintManager

            self.constraint_manager = ConstraintManager(self.cfg.constraints, self.num_envs, self.device)
            self.costs = torch.zeros(self.num_envs, self.constraint_manager.num_constraints, device=self.device)

    def _build_solver(self) -> None:
        s = self.cfg.sim
        is_cuda = wp.get_device(self.device).is_cuda
        # Torch and Warp use different CUDA streams: order them explicitly around every batch of Warp work.
        self._streams = None
        if is_cuda:
            self._streams = (wp.stream_from_torch(torch.cuda.current_stream(self.device)), wp.get_stream(self.device))
        self.solver = newton.solvers.SolverMuJoCo(
            self.model, solver=s.solver, integrator=s.integrator, cone=s.cone, iterations=s.iterations,
            ls_iterations=s.ls_iterations, njmax=s.njmax, nconmax=s.nconmax, tolerance=s.tolerance,
            use_mujoco_contacts=True)
        self.graph = None
        # warm-up step in every mode (kernels load, lazy solver buffers allocate, outside any capture); the reset that
        # follows puts the state back, so graph and eager stepping start from identical solver data
        with self._warp_section():
            self._simulate()
        if s.graph_capture == "always" or (s.graph_capture == "cuda" and is_cuda):
            with self._warp_section():
                with wp.ScopedCapture(device=self.device) as capture:
                    self._simulate()
            self.graph = capture.graph

    def _setup_compile(self) -> None:
        mode = self.cfg.torch_compile
        # the stages trace under torch.compile: no host reads, no index lists, random numbers from the block
        self.torch_compiled = mode == "always" or (mode == "auto" and torch.device(self.device).type == "cuda")
        stages = (self._pre_physics, self._post_physics, self._after_reset)
        # the mode the stages compile with ("auto" resolved for this device and backend)
        self.torch_compile_mode = resolve_compile_mode(self.cfg.torch_compile_mode, self.device,
                                                       self.cfg.torch_compile_backend)
        self.cuda_graphs = (self.torch_compiled and self.torch_compile_mode == "reduce-overhead"
                            and torch.device(self.device).type == "cuda")
        if self.torch_compiled:
            stages = compile_stages(stages, self.cfg.torch_compile_backend, self.torch_compile_mode)
        self._stage_pre, self._stage_post_physics, self._stage_after_reset = stages

    @contextlib.contextmanager
    def _warp_section(self):
        """Context: Warp work ordered after pending torch work, and torch work after it."""
        if self._streams is not None:
            self._streams[1].wait_stream(self._streams[0])
        try:
            yield
        finally:
            if self._streams is not None:
                self._streams[0].wait_stream(self._streams[1])

    # ------------------------------------------------------------------------------------------------ physics
    def _simulate(self) -> None:
        """``decimation`` substeps: explicit actuator torques, then one solver step each."""
        n = self.cfg.sim.decimation
        for k in range(n):
            self.actuator.compute(self.state_0, self.control, k, n)
            self.solver.step(self.state_0, self.state_1, self.control, None, self.cfg.sim.dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        if n % 2 == 1:  # keep the torch views (bound to the original state_0) valid
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def step_physics(self) -> None:
        with self._warp_section():
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._simulate()

    # ------------------------------------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        return self.obs_buf

    def step(self, actions: torch.Tensor):
        # No host read in here (except every ``log_interval`` steps): the CPU queues the torch work while the GPU
        # still runs the physics graph. Resets are therefore masked over all envs, never index lists. The torch
        # stages are compiled on CUDA (``EnvCfg.torch_compile``): fused, they launch a few kernels instead of ~1000.
        if self.cuda_graphs:  # the previous step's graph outputs may be overwritten from here on (copies went out)
            if self.common_step_counter < 3:  # before the stages' first compiled calls, and after the lazy buffers
                mark_static(self, self.device)
            torch.compiler.cudagraph_mark_step_begin()
        self._stage_pre(actions)
        self.step_physics()
        self.common_step_counter += 1
        done, stats, _ = self._run_stage("post", self._stage_post_physics, self._push_due())
        self.stats.add(stats)
        self._reset_warp(done)
        obs, _ = self._run_stage("after", self._stage_after_reset, done)
        if self.cuda_graphs:  # graph memory: the next replay rewrites it, while the runner still holds these
            obs = {k: v.clone() for k, v in obs.items()}
        self.obs_buf = TensorDict(obs, batch_size=[self.num_envs], device=self.device)
        self.extras = {"time_outs": self.time_out_buf.clone()}
        if self.constraint_manager is not None:
            self.extras["costs"] = self.costs.clone()  # the env's buffer is rewritten by the next step
        if self.common_step_counter % self.cfg.log_interval == 0:
            episode = self.stats.emit()
            if episode:
                self.extras["episode"] = episode
        rew = self.rew_buf.clone() if self.cuda_graphs else self.rew_buf
        return self.obs_buf, rew, done.clone(), self.extras

    def _run_stage(self, name: str, stage, *args):
        """Run a torch stage with its block of random numbers. The first call learns the block's width eagerly (its
        draws come straight from the generator); later calls draw the block in one call and run the (compiled)
        stage. Returns the stage's outputs and the number of random columns it took."""
        cols = self._rand_cols.get(name)
        if cols is None:
            eager = {"post": self._post_physics, "after": self._after_reset}[name]
            *out, used = eager(*args, None)
            self._rand_cols[name] = used
        else:
            u = torch.rand(self.num_envs, cols, device=self.device, generator=self.torch_gen)
            *out, used = stage(*args, u)
            if used > cols:  # a stage took more columns than on its first call: widen the block (one recompile)
                self._rand_cols[name] = used
        return (*out, used)

    def uniforms(self, u: torch.Tensor | None) -> Uniforms:
        return Uniforms(u, self.num_envs, self.torch_gen, self.device)

    # the torch stages of a step (compiled on CUDA: see _setup_compile)
    def _pre_physics(self, actions: torch.Tensor) -> None:
        self.last_actions.copy_(self.actions)
        self.last_joint_vel.copy_(self.joint_vel)
        self.last_body_vel_z.copy_(self.body_qd[:, :, 2])
        self.actions.copy_(torch.clamp(actions, -100.0, 100.0))
        self.actuator.target.copy_(self.default_joint_pos + self.action_scale * self.actions)

    def _post_physics(self, push: bool, u: torch.Tensor | None):
        """Derived state, pushes, task update, terminations, rewards, costs, statistics, and the joint-state part
        of the resets. Returns the done mask, the step's stacked statistics and the random columns taken."""
        rng = self.uniforms(u)
        self.episode_length_buf.add_(1)  # method calls, not `+=` on attributes (compile.py)
        self._refresh()
        push_u = rng.take(2)  # taken every step: the block's layout must not depend on the push schedule
        if push:
            domain_rand.push_robots(self.joint_qd_all, push_u, self.cfg.domain_rand.max_push_vel_xy)
        self.command_manager.update(rng)
        self._check_termination()
        self._compute_rewards()
        stats = StatBatch()
        self.command_manager.log(stats)
        if self.constraint_manager is not None:
            # like its rewards, a diverged world's costs are meaningless (and may be NaN): drop them
            self.costs.copy_(torch.where(self.diverged[:, None], 0.0, self.constraint_manager.compute(self)))
            for k, v in self.constraint_manager.log_dict(valid=~self.diverged).items():
                if k.endswith("_max"):
                    stats.add_max(k, v)
                else:
                    stats.add_mean(k, v)
        done = self.reset_buf
        self._log_episodes(done, stats)
        self._reset_joint_state(done, rng)
        return done, stats.stacked(), rng.col

    def _after_reset(self, mask: torch.Tensor, u: torch.Tensor | None):
        rng = self.uniforms(u)
        self._reset_rest(mask, rng)
        return self._observation_groups(rng), rng.col

    # ------------------------------------------------------------------------------------------------ state
    def _refresh(self) -> None:
        """Derived quantities from the state views (no copies of the physics state), into the buffers of
        ``_build_state_views``: in place, as CUDA graphs keep addresses (compile.py)."""
        if self._gather_joints:
            self.joint_pos.copy_(self.joint_q_all[:, self._q_sel])
            self.joint_vel.copy_(self.joint_qd_all[:, self._qd_sel])
        self.base_lin_vel.copy_(quat_rotate_inv(self.base_quat, self.base_lin_vel_w))
        self.base_ang_vel.copy_(quat_rotate_inv(self.base_quat, self.base_ang_vel_w))
        self.projected_gravity.copy_(quat_rotate_inv(self.base_quat, self.gravity_w))
        for key in self._sites_t:
            pos, quat, vel = self.site_state(key)
            getattr(self, f"{key}_pos_w").copy_(pos)
            getattr(self, f"{key}_quat_w").copy_(quat)
            getattr(self, f"{key}_vel_w").copy_(vel)

    def site_state(self, key: str):
        """World position, orientation and linear velocity of a named site (``ee``, ``camera``)."""
        b, tf = self._sites_t[key]
        bq = self.body_q[:, b]
        p = bq[:, :3] + quat_rotate(bq[:, 3:7], tf[:3].expand(self.num_envs, 3))
        q = quat_mul(bq[:, 3:7], tf[3:].expand(self.num_envs, 4))
        com = bq[:, :3] + quat_rotate(bq[:, 3:7], self._body_com[:, b])
        v = self.body_qd[:, b, :3] + torch.cross(self.body_qd[:, b, 3:6], p - com, dim=-1)
        return p, q, v

    def site_frame(self, key: str) -> tuple[int, torch.Tensor]:
        """(body index, local transform (7,): position + xyzw quaternion) of a named site (``ee``, ``camera``)."""
        if key not in self._sites_t:
            raise ConfigError(f"robot: site {key!r} is not configured; sites: {self.site_names}")
        return self._sites_t[key]

    def site_body_ang_vel(self, key: str) -> torch.Tensor:
        """(N, 3) world angular velocity of the body carrying a named site (a rigid camera turns with it)."""
        return self.body_qd[:, self._sites_t[key][0], 3:6]

    def command(self, name: str):
        """The command term ``name`` (``cfg.commands``)."""
        return self.command_manager[name]

    def terrain_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Bilinear terrain height at world (x, y) (rows along y, columns along x, as MuJoCo's hfield)."""
        # before the buffers exist (the env origins at construction) the host grid serves
        terrain = self._terrain if hasattr(self, "_terrain") else torch.as_tensor(self._terrain_np)
        return bilinear_height(terrain.to(xy.device), self._terrain_half, self._terrain_res, xy)

    def probe_contacts(self, key: str, margin: float = 0.01) -> torch.Tensor:
        """Per env: number of probe points of the watched bodies at or below the floor (+margin)."""
        bidx, pts = getattr(self, f"_probe_{key}_body"), getattr(self, f"_probe_{key}_pts")
        if bidx.numel() == 0:
            return torch.zeros(self.num_envs, device=self.device)
        bq = self.body_q[:, bidx]
        p = bq[..., :3] + quat_rotate(bq[..., 3:7], pts.expand(self.num_envs, -1, 3))
        below = p[..., 2] < self.terrain_height(p[..., :2]) + margin
        return below.float().sum(dim=1)

    def _push_due(self) -> bool:
        return domain_rand.push_due(self.cfg.domain_rand, self.has_floating_base, self.common_step_counter, self.dt)

    def _check_termination(self) -> None:
        self.diverged.copy_(self._diverged())
        self.terminated.copy_((self.probe_contacts("termination") > 0) | self.diverged)
        if self.has_floating_base:
            h = self.base_pos[:, 2] - self.terrain_height(self.base_pos[:, :2])
            self.terminated.logical_or_(h < self.cfg.min_base_height)
            self.terminated.logical_or_(self.projected_gravity[:, 2] > -0.3)  # tilted beyond ~72 deg
        self.time_out_buf.copy_(self.episode_length_buf >= self.max_episode_length)
        self.reset_buf.copy_(self.terminated | self.time_out_buf)

    def _diverged(self) -> torch.Tensor:
        """Worlds whose physics blew up (non-finite, or joint/base speeds no robot reaches)."""
        c = self.cfg
        jv, bv = self.joint_qd_all, self.base_lin_vel_w
        bad = ~torch.isfinite(self.joint_q_all).all(dim=1) | ~torch.isfinite(jv).all(dim=1)
        bad |= (jv[:, self._qd_sel].abs() > c.divergence_joint_vel).any(dim=1)
        if self.has_floating_base:
            bad |= ~(bv.norm(dim=1) <= c.divergence_base_vel)  # also catches NaN
        return bad

    def _compute_rewards(self) -> None:
        self.rew_buf.zero_()
        keep = ~self.diverged
        for name, term in self.reward_terms.items():
            r = term.func(self, **term.params) * (term.weight * self.dt)
            if term.func is not mdp.termination:  # a diverged world earns only its termination penalty
                r = torch.where(keep, r, torch.zeros_like(r))
            self.rew_buf.add_(r)
            self.episode_sums[name].add_(r)

    def _log_episodes(self, done: torch.Tensor, stats: StatBatch) -> None:
        """Episode statistics of the envs that end now (mask), into ``stats``; their sums are cleared."""
        for name, s in self.episode_sums.items():
            stats.add_mean(f"Episode_Reward/{name}", s / self.cfg.episode_length_s, done)
            s.masked_fill_(done, 0.0)
        stats.add_mean("Episode_Termination/terminated", self.terminated, done)
        stats.add_mean("Episode_Termination/time_out", self.time_out_buf, done)
        stats.add_mean("Episode_Termination/diverged", self.diverged, done)

    def reset(self, mask: torch.Tensor | None = None) -> TensorDict:
        """Reset the envs where ``mask`` (num_envs,) bool is set (all when ``None``) outside the step, and return the
        observations of every env (recomputed: the step computes them only at its end)."""
        if mask is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        elif mask.shape != (self.num_envs,) or mask.dtype != torch.bool:
            raise ConfigError(f"reset: mask must be a bool tensor of shape ({self.num_envs},), "
                              f"got {mask.dtype} {tuple(mask.shape)}")
        self._reset_envs(mask.to(self.device))
        self._compute_observations()
        return self.obs_buf

    def reset_idx(self, env_ids: torch.Tensor) -> None:
        """Reset the given envs (indices); see :meth:`_reset_envs`."""
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[torch.as_tensor(env_ids, device=self.device, dtype=torch.long)] = True
        self._reset_envs(mask)

    def _reset_envs(self, mask: torch.Tensor) -> None:
        """Reset the envs where ``mask`` (num_envs,) bool is set: base at its origin, joints at default +
        U(-noise, noise), zero velocity; then the task's reset. Computed for all envs and selected by the mask, so
        it needs no host read; the random draws are taken for every env (deterministic under the seed)."""
        self._reset_joint_state(mask, self.uniforms(None))
        self._reset_warp(mask)
        self._reset_rest(mask, self.uniforms(None))

    def _reset_joint_state(self, mask: torch.Tensor, rng: Uniforms) -> None:
        n, m1 = self.num_envs, mask[:, None]
        noise = rng.take(self.num_actions) * 2 - 1
        q = torch.clamp(self.default_joint_pos + noise * self.reset_noise,
                        self.soft_joint_limits[:, 0], self.soft_joint_limits[:, 1])
        jq = self.joint_q_all
        jq[:, self._q_sel] = torch.where(m1, q, jq[:, self._q_sel])
        if self.has_floating_base:
            init = self.cfg.init_state
            pose_u = rng.take(3) * 2 - 1
            xy = torch.cat([pose_u[:, :2] * init.pos_xy, torch.zeros(n, 1, device=self.device)], dim=-1)
            jq[:, 0:3] = torch.where(m1, self.env_origins + self._init_offset + xy, jq[:, 0:3])
            jq[:, 3:7] = torch.where(m1, quat_from_yaw(pose_u[:, 2] * init.yaw), jq[:, 3:7])
        self.joint_qd_all.masked_fill_(m1, 0.0)
        self.actuator.target.copy_(torch.where(m1, q, self.actuator.target))
        self._world_mask_buf[:n] = mask  # read by _reset_warp (written here, before its Warp section)

    def _reset_warp(self, mask: torch.Tensor) -> None:
        """The solver and kinematics part of a reset (Warp, masked by the world mask of ``_reset_joint_state``)."""
        with self._warp_section():
            # the solver's warm start and applied forces of these worlds are stale (or NaN after a divergence)
            self.solver.reset(self.state_0, world_mask=self._wp_world_mask, flags=0)
            newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0,
                           mask=self._wp_env_mask)

    def _reset_rest(self, mask: torch.Tensor, rng: Uniforms) -> None:
        # the actuator outputs still hold the last step's (observed: arm current, torques; NaN after a divergence)
        for buf in (self.actuator.tau_motor, self.actuator.omega_motor, self.actuator.tau_joint, self.actuator.current,
                    self.actions, self.last_actions, self.last_joint_vel, self.last_body_vel_z):
            buf.masked_fill_(mask.view(-1, *([1] * (buf.dim() - 1))), 0.0)
        self.episode_length_buf.masked_fill_(mask, 0)
        self._refresh()
        self.command_manager.reset(mask, rng)

    # ------------------------------------------------------------------------------------------------ obs
    def _compute_observations(self) -> None:
        self.obs_buf = TensorDict(self._observation_groups(self.uniforms(None)), batch_size=[self.num_envs],
                                  device=self.device)

    def _observation_groups(self, rng: Uniforms) -> dict[str, torch.Tensor]:
        groups = {}
        for gname, group in self.cfg.observations.items():
            parts = []
            for term in group.terms.values():
                x = term.func(self, **term.params) * term.scale
                if gname == "policy" and group.enable_noise and term.noise is not None and term.noise.scale > 0:
                    x = x + (rng.take_like(x) * 2 - 1) * term.noise.scale
                if term.clip is not None:
                    x = torch.clamp(x, -term.clip, term.clip)
                parts.append(x.reshape(self.num_envs, -1))
            g = torch.cat(parts, dim=-1)
            # backstop: a world that diverged this step was reset above, but no non-finite value of it may reach the
            # running observation normalizers (one NaN there poisons every env, and every rank)
            groups[gname] = torch.where(self.diverged[:, None], torch.nan_to_num(g, 0.0, 0.0, 0.0), g)
        return groups

    def close(self) -> None:
        pass

