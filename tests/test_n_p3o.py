"""NP3O algorithm: storage, cost GAE + normalization, penalty direction, kappa schedule, save/load, config errors."""

from __future__ import annotations

import copy
import math
import sys

import pytest
import torch
from tensordict import TensorDict
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from legged_badminton.algorithms.benchmark_task import PointMassSpeedCfg, PointMassSpeedEnv, point_mass_speed
from legged_badminton.algorithms.constraints import ConstraintManager, ConstraintTermCfg
from legged_badminton.algorithms.cost_storage import CostRolloutStorage
from legged_badminton.algorithms.n_p3o import NP3O
from legged_badminton.errors import ConfigError, InputError

NP3O_PATH = "legged_badminton.algorithms.n_p3o:NP3O"


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny networks: one torch thread is faster and does not thrash a shared CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def train_cfg(steps: int = 8, **alg) -> dict:
    return {
        "num_steps_per_env": steps,
        "save_interval": 10**9,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": NP3O_PATH,
            "num_learning_epochs": 2,
            "num_mini_batches": 4,
            "learning_rate": 1e-3,
            **alg,
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [16, 16],
            "distribution_cfg": {"class_name": "HeteroscedasticGaussianDistribution", "init_std": 0.5, "std_type": "log"},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": [16, 16]},
    }


def two_constraints() -> dict[str, ConstraintTermCfg]:
    return {
        "speed": ConstraintTermCfg(func=point_mass_speed, limit=0.3, kappa_init=0.5, kappa_max=2.0),
        "speed_ind": ConstraintTermCfg(func=point_mass_speed, limit=0.5, cost_type="indicator", budget=0.01),
    }


def make_runner(num_envs: int = 16, steps: int = 8, seed: int = 0, terms=None, **alg) -> OnPolicyRunner:
    """Point-mass env with ``terms`` (default two_constraints()) and an NP3O runner; ``alg`` goes to cfg["algorithm"]."""
    torch.manual_seed(seed)
    cfg = PointMassSpeedCfg(num_envs=num_envs, constraints=terms or two_constraints())
    env = PointMassSpeedEnv(cfg, seed=seed)
    return OnPolicyRunner(env, train_cfg(steps, **alg), log_dir=None, device="cpu")


def rollout(runner: OnPolicyRunner) -> TensorDict:
    """Fill the storage like OnPolicyRunner.learn does, without the update."""
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
    return obs


def test_storage_shapes_and_mini_batches():
    runner = make_runner(num_envs=16, steps=8)
    alg = runner.alg
    assert isinstance(alg, NP3O) and alg.constraint_names == ["speed", "speed_ind"]
    obs = rollout(runner)
    st = alg.storage
    assert isinstance(st, CostRolloutStorage)
    for name in ("costs", "cost_values", "cost_returns", "cost_advantages"):
        assert getattr(st, name).shape == (8, 16, 2), name
    with torch.inference_mode():
        alg.compute_returns(obs)
    batches = list(st.mini_batch_generator(4, 1))
    assert len(batches) == 4
    for b in batches:
        assert b.cost_advantages.shape == (32, 2) and b.cost_returns.shape == (32, 2) and b.cost_values.shape == (32, 2)
        assert b.advantages.shape == (32, 1) and b.actions.shape == (32, 2)
    # Every sample is used exactly once per epoch, and cost fields travel with the same indices as values.
    flat_v, flat_cv = st.values.flatten(0, 1), st.cost_values.flatten(0, 1)
    for b in batches:
        idx = [int((flat_v[:, 0] == v).nonzero()[0]) for v in b.values[:, 0]]
        torch.testing.assert_close(flat_cv[idx], b.cost_values)


def test_costs_bootstrapped_on_time_outs():
    runner = make_runner(num_envs=6, steps=4)
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        alg.act(obs)
        cost_values = alg.transition.cost_values.clone()
        costs = torch.rand(6, 2)
        time_outs = torch.tensor([True, False, True, False, False, False])
        extras = {"costs": costs, "time_outs": time_outs}
        alg.process_env_step(obs, torch.zeros(6), time_outs, extras)
    expected = costs + alg.gamma * cost_values * time_outs.float().unsqueeze(1)
    torch.testing.assert_close(alg.storage.costs[0], expected)


def test_missing_or_misshaped_costs_fail_clearly():
    runner = make_runner(num_envs=4, steps=2)
    alg = runner.alg
    obs = runner.env.get_observations()
    with torch.inference_mode():
        alg.act(obs)
        with pytest.raises(InputError, match=r"extras\['costs'\] must be a tensor of shape \(4, 2\), got NoneType"):
            alg.process_env_step(obs, torch.zeros(4), torch.zeros(4), {})
        with pytest.raises(InputError, match=r"got \(4, 3\)"):
            alg.process_env_step(obs, torch.zeros(4), torch.zeros(4), {"costs": torch.zeros(4, 3)})


def _reference_gae(costs, values, last_values, dones, gamma, lam):
    """Plain per-env, per-constraint loop (the test's independent reference)."""
    t_len, n, k = costs.shape
    returns = torch.zeros_like(costs)
    for e in range(n):
        for c in range(k):
            adv = 0.0
            for t in reversed(range(t_len)):
                nxt = last_values[e, c] if t == t_len - 1 else values[t + 1, e, c]
                nt = 1.0 - float(dones[t, e, 0])
                delta = costs[t, e, c] + nt * gamma * nxt - values[t, e, c]
                adv = delta + nt * gamma * lam * adv
                returns[t, e, c] = adv + values[t, e, c]
    return returns


def test_cost_gae_and_per_constraint_normalization():
    runner = make_runner(num_envs=5, steps=6)
    alg = runner.alg
    obs = rollout(runner)
    st = alg.storage
    g = torch.Generator().manual_seed(3)
    # Overwrite with hand-made data: constraint 1 has costs 100x larger than constraint 0.
    st.costs.copy_(torch.rand(6, 5, 2, generator=g) * torch.tensor([1.0, 100.0]))
    st.cost_values.copy_(torch.rand(6, 5, 2, generator=g) * torch.tensor([1.0, 100.0]))
    st.dones.copy_((torch.rand(6, 5, 1, generator=g) < 0.3).byte())
    with torch.inference_mode():
        last = alg.cost_critic(obs)
        alg.compute_returns(obs)
    ref = _reference_gae(st.costs, st.cost_values, last, st.dones, alg.gamma, alg.lam)
    torch.testing.assert_close(st.cost_returns, ref)
    raw = (ref - st.cost_values).flatten(0, 1)
    adv = st.cost_advantages.flatten(0, 1)
    torch.testing.assert_close(adv.mean(0), torch.zeros(2), atol=1e-5, rtol=0)
    torch.testing.assert_close(adv.std(0), torch.ones(2))
    torch.testing.assert_close(adv, (raw - raw.mean(0)) / raw.std(0))
    # Normalized violation: ((1 - gamma) J_C - budget) / sigma, budgets from the term configs (0, 0.01) ...
    excess = (1 - alg.gamma) * ref.flatten(0, 1).mean(0) - torch.tensor([0.0, 0.01])
    torch.testing.assert_close(alg.cost_violation, excess / raw.std(0))
    # ... and the paper's form with the mean cost advantage added, ((1 - gamma) J_C - budget + mu) / sigma.
    alg.violation_adv_mean = True
    with torch.inference_mode():
        alg.compute_returns(obs)
    torch.testing.assert_close(alg.cost_violation, (excess + raw.mean(0)) / raw.std(0))


def test_cost_penalty_is_gated_and_scales_with_kappa():
    runner = make_runner(num_envs=4, steps=2)
    alg = runner.alg
    ratio = torch.tensor([0.7, 1.0, 0.9, 1.1])
    adv = torch.tensor([[1.0, -1.0], [0.5, 2.0], [-1.0, 1.0], [2.0, 0.0]])
    alg.kappa = torch.tensor([1.0, 1.0])
    alg.cost_violation = torch.tensor([100.0, -100.0])  # first violated, second satisfied with a wide margin
    pen1, loss_c = alg.cost_penalty(ratio, adv)
    clipped = ratio.clamp(0.8, 1.2)
    # The surrogate minus its value at r = 1 (the control variate): mean(max(r A, clip(r) A) - A) + viol.
    surr0 = (torch.max(ratio * adv[:, 0], clipped * adv[:, 0]) - adv[:, 0]).mean()
    torch.testing.assert_close(loss_c[0], surr0 + 100.0)
    torch.testing.assert_close(pen1, surr0 + 100.0)  # relu() removes the satisfied constraint
    alg.kappa = torch.tensor([3.0, 1.0])
    pen3, _ = alg.cost_penalty(ratio, adv)
    torch.testing.assert_close(pen3, 3 * pen1)
    # The gradient lowers the probability ratio of samples with positive cost advantage.
    r = ratio.clone().requires_grad_(True)
    alg.cost_penalty(r, adv)[0].backward()
    assert r.grad[3] > 0 and r.grad[2] < 0
    # Pessimistic clipping: a sample whose ratio already moved past the clip in the favourable direction gets no push.
    r2 = torch.tensor([0.7, 1.0, 1.3, 1.1], requires_grad=True)
    alg.cost_penalty(r2, adv)[0].backward()
    assert r2.grad[2] == 0
    # At r = 1 the gate sees exactly the violation term, whatever the mini-batch's mean advantage; the paper's
    # form (no control variate) adds that mean, and the gradient is the same either way.
    ones = torch.ones(4, requires_grad=True)
    _, at_one = alg.cost_penalty(ones, adv)
    torch.testing.assert_close(at_one, alg.cost_violation)
    at_one[0].backward()
    grad_cv = ones.grad.clone()
    alg.cost_control_variate = False
    ones.grad = None
    _, at_one_paper = alg.cost_penalty(ones, adv)
    torch.testing.assert_close(at_one_paper, adv.mean(0) + alg.cost_violation)
    at_one_paper[0].backward()
    torch.testing.assert_close(ones.grad, grad_cv)


class _BanditEnv(VecEnv):
    """One-step episodes: reward -(a - 1)^2, constraint a <= 0 (hinge cost relu(a)). Unconstrained optimum violates."""

    def __init__(self, num_envs: int, kappa: float):
        self.num_envs, self.num_actions, self.max_episode_length = num_envs, 1, 1
        self.device, self.cfg = torch.device("cpu"), {}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.action = torch.zeros(num_envs)
        self.constraint_manager = ConstraintManager(
            {"a": ConstraintTermCfg(func=lambda env: env.action, limit=0.0, kappa_init=kappa, kappa_max=kappa)},
            num_envs,
        )

    def get_observations(self):
        return TensorDict({"policy": torch.ones(self.num_envs, 2)}, batch_size=[self.num_envs])

    def step(self, actions):
        self.action = actions[:, 0].clamp(-2.0, 2.0)
        reward = -((self.action - 1.0) ** 2)
        costs = self.constraint_manager.compute(self).clone()
        dones = torch.ones(self.num_envs)
        return self.get_observations(), reward, dones, {"costs": costs}


def _train_bandit(kappa: float, iterations: int = 25) -> float:
    torch.manual_seed(0)
    env = _BanditEnv(64, kappa)
    cfg = train_cfg(steps=4, kappa_schedule="constant", entropy_coef=0.0, gamma=0.0, lam=0.0, num_learning_epochs=4)
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    runner.learn(iterations)
    with torch.inference_mode():
        return float(runner.alg.get_policy()(env.get_observations()).mean())


def test_higher_kappa_lowers_the_cost():
    # kappa 0.2 moves the optimum by less than run-to-run numerics (on some CPUs it lands above the free one)
    a_free, a_low, a_high = _train_bandit(0.0), _train_bandit(0.5), _train_bandit(3.0)
    cost = lambda a: max(a, 0.0)  # noqa: E731
    assert a_free > 0.5  # no penalty: heads for the unconstrained optimum a = 1
    assert cost(a_high) < cost(a_low) < cost(a_free)
    assert cost(a_high) < 0.25 * cost(a_free)


def test_kappa_schedules():
    runner = make_runner(num_envs=4, steps=2, kappa_schedule="exponential", kappa_growth=2.0)
    alg = runner.alg  # kappa_init (0.5, 0.1), kappa_max (2.0, 1.0)
    for _ in range(3):
        alg._step_kappa()
        alg.num_updates += 1
    torch.testing.assert_close(alg.kappa, torch.tensor([2.0, 0.8]))
    alg._step_kappa()
    torch.testing.assert_close(alg.kappa, torch.tensor([2.0, 1.0]))  # capped at kappa_max
    lin = make_runner(num_envs=4, steps=2, kappa_schedule="linear", kappa_ramp_iterations=4).alg
    lin._step_kappa()
    torch.testing.assert_close(lin.kappa, torch.tensor([0.5 + 1.5 / 4, 0.1 + 0.9 / 4]))
    const = make_runner(num_envs=4, steps=2, kappa_schedule="constant").alg
    const._step_kappa()
    torch.testing.assert_close(const.kappa, torch.tensor([0.5, 0.1]))
    with pytest.raises(ConfigError, match="kappa_schedule: expected one of"):
        make_runner(num_envs=4, steps=2, kappa_schedule="cosine")


def test_the_kl_adaptive_learning_rate_moves_once_per_mini_batch():
    """rsl-rl's rule in N-P3O's update: x1.5 per mini-batch while the KL is under half the target, /1.5 while it is
    over twice the target, within [1e-5, 1e-2]; the kappa schedule must not shadow PPO's learning-rate schedule."""
    # 2 epochs x 4 mini-batches; the first sees the rollout's own policy (KL exactly 0: no step), 7 steps follow
    for desired_kl, expected in ((10.0, 1e-2), (1e-12, 1e-3 / 1.5**7)):
        runner = make_runner(num_envs=16, steps=8, schedule="adaptive", desired_kl=desired_kl,
                             kappa_schedule="linear")
        alg = runner.alg
        assert alg.schedule == "adaptive" and alg.kappa_schedule.kind == "linear"
        obs = rollout(runner)
        with torch.inference_mode():
            alg.compute_returns(obs)
        alg.update()
        assert alg.learning_rate == pytest.approx(expected)
        assert all(g["lr"] == pytest.approx(expected) for g in alg.optimizer.param_groups)


def test_adaptive_kappa_follows_the_cost_relative_to_the_budget():
    terms = {
        "a": ConstraintTermCfg(func=point_mass_speed, limit=0.3, kappa_init=0.5, kappa_max=2.0, budget=0.1),
        "b": ConstraintTermCfg(func=point_mass_speed, limit=0.5, kappa_init=0.1, cost_type="indicator", budget=0.01),
    }
    alg = make_runner(num_envs=4, steps=2, terms=terms, kappa_schedule="adaptive", kappa_lr=0.2, kappa_min=0.05).alg
    # Over budget raises kappa by kappa_lr per unit of relative excess, under budget lowers it.
    alg.rollout_mean_cost = torch.tensor([0.15, 0.0])  # +50 % and -100 % of the budgets
    alg._step_kappa()
    torch.testing.assert_close(alg.kappa, torch.tensor([0.6, 0.05]))  # 0.1 - 0.2 clipped to kappa_min
    # The relative excess is clipped to [-1, 1]: a rollout far over budget moves kappa by kappa_lr at most.
    alg.rollout_mean_cost = torch.tensor([10.0, 0.005])  # +9900 %, -50 %
    alg._step_kappa()
    torch.testing.assert_close(alg.kappa, torch.tensor([0.8, 0.05]))
    alg.rollout_mean_cost = torch.tensor([0.0, 0.03])  # -100 %, +200 %
    alg._step_kappa()
    torch.testing.assert_close(alg.kappa, torch.tensor([0.6, 0.25]))
    alg.rollout_mean_cost = torch.tensor([1.0, 1.0])
    for _ in range(10):
        alg._step_kappa()
    torch.testing.assert_close(alg.kappa, torch.tensor([2.0, 1.0]))  # capped at kappa_max
    # In training the signal is the rollout's measured mean cost per step.
    runner = make_runner(num_envs=16, steps=8, terms=terms, kappa_schedule="adaptive", kappa_lr=0.01)
    obs = rollout(runner)
    with torch.inference_mode():
        runner.alg.compute_returns(obs)
    costs = runner.alg.storage.costs  # no time-outs in 8 steps: raw costs
    runner.alg.update()
    torch.testing.assert_close(runner.alg.rollout_mean_cost, costs.mean((0, 1)))
    excess = ((costs.mean((0, 1)) - torch.tensor([0.1, 0.01])) / torch.tensor([0.1, 0.01])).clamp(-1.0, 1.0)
    expected = torch.minimum(torch.clamp(torch.tensor([0.5, 0.1]) + 0.01 * excess, 0.0), torch.tensor([2.0, 1.0]))
    torch.testing.assert_close(runner.alg.kappa, expected)
    assert (runner.alg.kappa - torch.tensor([0.5, 0.1])).abs().min() > 1e-4  # both kappas really moved
    with pytest.raises(ConfigError, match="kappa_lr: expected a number > 0"):
        make_runner(num_envs=4, steps=2, terms=terms, kappa_schedule="adaptive", kappa_lr=0.0)
    with pytest.raises(ConfigError, match="kappa_min: expected 0 <= kappa_min <= every kappa_init"):
        make_runner(num_envs=4, steps=2, terms=terms, kappa_schedule="adaptive", kappa_min=0.3)  # > 0.1
    with pytest.raises(ConfigError, match="needs every budget > 0"):
        make_runner(num_envs=4, steps=2, kappa_schedule="adaptive")  # two_constraints(): "speed" has budget 0


def test_update_logs_constraint_stats_and_std_spread():
    runner = make_runner(num_envs=16, steps=8)
    alg = runner.alg
    obs = rollout(runner)
    with torch.inference_mode():
        alg.compute_returns(obs)
        # The std head starts state-independent (rsl-rl zeroes its weights): no spread across states yet.
        alg.actor(obs, stochastic_output=True)
        assert float(alg.actor.output_std.mean(-1).std()) < 1e-6
    losses = alg.update()
    for name in ("speed", "speed_ind"):
        for stat in ("kappa", "violation_rate", "mean_cost", "cost_return", "violation_term", "cost_surrogate"):
            assert f"{name}/{stat}" in losses
    assert losses["speed/kappa"] == pytest.approx(0.5)
    assert 0.0 <= losses["speed/violation_rate"] <= 1.0
    for key in ("value", "surrogate", "entropy", "cost_value", "cost_penalty", "action_std_mean", "action_std_spread"):
        assert key in losses
    # After one update the std depends on the state, and the logged spread says so.
    assert losses["action_std_spread"] > 1e-4
    with torch.inference_mode():
        alg.actor(obs, stochastic_output=True)
        assert float(alg.actor.output_std.mean(-1).std()) > 1e-4
    assert alg.num_updates == 1


def test_update_reads_its_losses_once_not_per_mini_batch(monkeypatch):
    """The logged losses are summed on the device: the update's ``.item()`` / ``.tolist()`` reads do not grow with
    the number of mini-batches (each was a host-device synchronization on the GPU). The KL-adaptive learning rate
    (off here) still compares on the host, once per mini-batch, as rsl-rl's PPO does."""
    counts = {}
    for mini_batches in (2, 8):
        runner = make_runner(num_envs=16, steps=8, num_mini_batches=mini_batches, schedule="fixed")
        alg = runner.alg
        obs = rollout(runner)
        with torch.inference_mode():
            alg.compute_returns(obs)
        reads = [0]
        for name in ("item", "tolist"):
            orig = getattr(torch.Tensor, name)

            def counted(self, *a, _orig=orig, **k):
                # torch's own CPU-side reads (Adam's step counter lives on the host) are not device reads
                if not sys._getframe(1).f_globals.get("__name__", "").startswith("torch."):
                    reads[0] += 1
                return _orig(self, *a, **k)
            monkeypatch.setattr(torch.Tensor, name, counted)
        losses = alg.update()
        monkeypatch.undo()
        counts[mini_batches] = reads[0]
        assert all(math.isfinite(losses[k]) for k in ("value", "surrogate", "entropy", "cost_value", "cost_penalty"))
    assert counts[2] == counts[8]


def test_save_load_round_trip(tmp_path):
    runner = make_runner(num_envs=16, steps=8, kappa_schedule="exponential", kappa_growth=1.5)
    runner.learn(2)
    runner.alg.entropy_coef = 0.0123
    path = str(tmp_path / "model.pt")
    runner.save(path)

    other = make_runner(num_envs=16, steps=8, seed=5, kappa_schedule="exponential", kappa_growth=1.5)
    a, b = runner.alg, other.alg
    assert not torch.equal(a.kappa, b.kappa)
    other.load(path)
    for key, value in a.cost_critic.state_dict().items():
        torch.testing.assert_close(b.cost_critic.state_dict()[key], value)
    for key, value in a.actor.state_dict().items():
        torch.testing.assert_close(b.actor.state_dict()[key], value)
    torch.testing.assert_close(b.kappa, a.kappa)
    assert b.num_updates == a.num_updates == 2 and b.entropy_coef == pytest.approx(0.0123)
    # Loading with kappa disabled keeps the fresh schedule state.
    fresh = make_runner(num_envs=16, steps=8, seed=5)
    fresh.load(path, load_cfg={"actor": True, "critic": True, "cost_critic": True, "kappa": False})
    torch.testing.assert_close(fresh.alg.kappa, torch.tensor([0.5, 0.1]))
    # A checkpoint of other constraints is refused.
    renamed = {"v": ConstraintTermCfg(func=point_mass_speed, limit=0.3), "w": ConstraintTermCfg(func=point_mass_speed, limit=0.5)}
    mismatched = make_runner(num_envs=16, steps=8, terms=renamed)
    with pytest.raises(ConfigError, match=r"checkpoint constraints \['speed', 'speed_ind'\] differ"):
        mismatched.load(path)


def test_train_cfg_naming_unknown_constraint_fails_clearly():
    with pytest.raises(ConfigError, match=r"algorithm.constraints: unknown constraint 'arm_current'.*\['speed', 'speed_ind'\]"):
        make_runner(num_envs=4, steps=2, constraints=["arm_current"])


def test_train_cfg_selects_subset_of_env_constraints():
    runner = make_runner(num_envs=8, steps=4, constraints=["speed_ind"])
    alg = runner.alg
    assert alg.constraint_names == ["speed_ind"] and alg.storage.costs.shape == (4, 8, 1)
    rollout(runner)
    values = runner.env.constraint_manager.values[:, 1]
    torch.testing.assert_close(alg.storage.costs[-1, :, 0], (values > 0.5).float())


def test_unknown_algorithm_key_and_missing_manager_fail_clearly():
    with pytest.raises(ConfigError, match=r"algorithm.kappa_grwth: not an NP3O/PPO option"):
        make_runner(num_envs=4, steps=2, kappa_grwth=1.1)
    env = PointMassSpeedEnv(PointMassSpeedCfg(num_envs=4))
    env.constraint_manager = None
    with pytest.raises(ConfigError, match="NP3O needs env.constraint_manager"):
        OnPolicyRunner(env, train_cfg(2), log_dir=None, device="cpu")


def test_multi_gpu_parameter_lists_include_cost_critic():
    alg = make_runner(num_envs=4, steps=2).alg
    reduced = {id(p) for p in alg.reduced_parameters()}
    assert {id(p) for p in alg.cost_critic.parameters()} <= reduced
    assert {id(p) for p in alg.actor.parameters()} <= reduced and {id(p) for p in alg.critic.parameters()} <= reduced
    optimized = {id(p) for group in alg.optimizer.param_groups for p in group["params"]}
    assert reduced == optimized


def test_policy_objective_is_normalized_by_one_plus_kappa():
    """Default: (surrogate + penalty) / (1 + sum kappa); normalize_policy_loss=False gives the paper's plain sum."""
    alg = make_runner(num_envs=4, steps=2).alg
    assert alg.normalize_policy_loss
    alg.kappa = torch.tensor([1.5, 0.5])
    surrogate, penalty = torch.tensor(0.6), torch.tensor(0.9)
    torch.testing.assert_close(alg.policy_objective(surrogate, penalty), torch.tensor(1.5 / 3.0))
    alg.kappa = torch.tensor([0.0, 0.0])
    torch.testing.assert_close(alg.policy_objective(surrogate, penalty), torch.tensor(1.5))
    paper = make_runner(num_envs=4, steps=2, normalize_policy_loss=False).alg
    paper.kappa = torch.tensor([1.5, 0.5])
    torch.testing.assert_close(paper.policy_objective(surrogate, penalty), torch.tensor(1.5))
