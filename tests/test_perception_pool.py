import pytest
import torch

from legged_badminton.perception import (PerceptionConfigError, PerceptionInputError, ShuttleFlightModel,
                                         TrajectoryPool, TrajectoryPoolConfig)


@pytest.fixture(scope="module")
def pool():
    return TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=256), torch.Generator().manual_seed(0),
                                   dtype=torch.float64)


def test_initial_states_follow_the_supplement_distribution(pool):
    p0, v0 = pool.pos[:, 0], pool.vel[:, 0]
    for vals, (lo, hi) in [(p0[:, 0], (6, 7)), (p0[:, 1], (-2, 2)), (p0[:, 2], (-0.5, 2.5)),
                           (v0[:, 0], (-19, -13)), (v0[:, 1], (-3, 3)), (v0[:, 2], (9, 15)), (pool.L, (3.7, 4.5))]:
        assert vals.min() >= lo and vals.max() <= hi
        assert vals.max() - vals.min() > 0.8 * (hi - lo)  # spread over the range, not a constant
    assert (pool.pos[torch.arange(len(pool)), pool.length - 1, 2] < pool.config.z_end).all()


def test_same_seed_same_pool():
    a = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=8), torch.Generator().manual_seed(3))
    b = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=8), torch.Generator().manual_seed(3))
    assert torch.equal(a.pos, b.pos)


def test_align_puts_the_swing_height_crossing_at_the_swing_time(pool):
    g = torch.Generator().manual_seed(1)
    h = 1.5 + 0.5 * torch.rand(64, generator=g, dtype=torch.float64)
    with pytest.raises(PerceptionInputError):  # drag keeps flat launches low: not every trajectory reaches 2 m
        pool.align(pool.sample(256, g), torch.full((256,), 2.0, dtype=torch.float64), 1.0)
    idx = pool.sample_for_height(h, g)
    assert (pool.apex[idx] > h).all()
    T = 1.0 + 2.0 * torch.rand(64, generator=g, dtype=torch.float64)
    off = torch.randn(64, 2, generator=g, dtype=torch.float64)
    track = pool.align(idx, h, T, off)
    assert torch.allclose(track.intercept[:, 2], h, atol=1e-6)
    p_before, v_before, _ = pool.lookup(track, T - 0.02)
    assert (p_before[:, 2] > h).all() and (v_before[:, 2] < 0).all()  # descending through h
    # Translation: the stored trajectory shifted by the offset.
    t_c, _ = pool.crossing_time(idx, h)
    assert torch.allclose(track.t_launch, T - t_c)
    assert torch.allclose(pool.lookup(track, track.t_launch)[0][:, :2], pool.pos[idx, 0, :2] + off, atol=1e-9)


def test_lookup_pads_before_launch_and_matches_the_flight_model(pool):
    idx = torch.tensor([0, 1, 2])
    track = pool.align(idx, torch.full((3,), 1.8, dtype=torch.float64), torch.tensor([1.5, 2.0, 2.5],
                                                                                     dtype=torch.float64))
    p, v, flying = pool.lookup(track, track.t_launch - 0.3)
    assert not flying.any() and torch.allclose(p, pool.pos[idx, 0]) and (v == 0).all()
    # Between samples (Hermite) the state agrees with integrating the flight model from the launch state.
    tau = torch.tensor([0.123, 0.456, 0.789], dtype=torch.float64)
    p, v, flying = pool.lookup(track, track.t_launch + tau)
    assert flying.all()
    for i in range(3):
        f = ShuttleFlightModel(L=float(pool.L[idx[i]]))
        pr, vr = f.step(pool.pos[idx[i], 0], pool.vel[idx[i], 0], float(tau[i]), substeps=50)
        assert torch.allclose(p[i], pr, atol=1e-5) and torch.allclose(v[i], vr, atol=1e-3)


def test_lookup_sequence_is_the_padded_trajectory_at_the_control_rate(pool):
    idx = torch.tensor([5, 6])
    track = pool.align(idx, torch.tensor([1.6, 1.9], dtype=torch.float64), torch.tensor([1.0, 1.2],
                                                                                        dtype=torch.float64))
    P, V, F = pool.lookup_sequence(track, 0.0, 150)
    assert P.shape == (2, 150, 3) and F.shape == (2, 150)
    k = 77
    p, v, f = pool.lookup(track, torch.full((2,), k * pool.dt, dtype=torch.float64))
    assert torch.allclose(P[:, k], p) and torch.equal(F[:, k], f)


def test_unreachable_height_and_bad_config_raise(pool):
    with pytest.raises(PerceptionInputError):
        pool.align(torch.tensor([0]), torch.tensor([50.0], dtype=torch.float64), torch.tensor([1.0]))
    with pytest.raises(PerceptionConfigError):
        TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=4, v0_x=(1.0, -1.0)))
