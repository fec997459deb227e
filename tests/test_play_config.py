"""play_env_cfg: the training randomization off (unless asked), the observation layout and the task unchanged."""

from legged_badminton.envs import get_task
from legged_badminton.envs.base.config import ActuatorRandCfg
from legged_badminton.envs.play_config import play_env_cfg


def test_noise_domain_randomization_and_pushes_are_off_in_a_copy():
    train = get_task("anymal_badminton").env_cfg()
    play = play_env_cfg(train)
    assert train.observations["policy"].enable_noise and train.domain_rand.push_interval_s is not None  # untouched
    assert not any(g.enable_noise for g in play.observations.values())
    dr = play.domain_rand
    assert dr.friction_range is None and dr.added_base_mass_range is None and dr.push_interval_s is None
    # the randomized actuator quantities stay (the critic's actuator_rand rows keep their width), pinned to 1
    for group, r in train.domain_rand.actuators.items():
        pinned = dr.actuators[group]
        for q in ActuatorRandCfg.QUANTITIES:
            assert (getattr(pinned, q) is None) == (getattr(r, q) is None)
            assert getattr(pinned, q) in (None, (1.0, 1.0))
    # the task is the task: commands, terms, perception, episode
    assert list(play.observations["policy"].terms) == list(train.observations["policy"].terms)
    assert play.commands["shuttle"].perception == "ekf" and play.episode_length_s == train.episode_length_s


def test_each_part_can_be_kept():
    train = get_task("anymal_badminton").env_cfg()
    play = play_env_cfg(train, noise=True, domain_rand=True, pushes=True)
    assert play.observations["policy"].enable_noise
    assert play.domain_rand.friction_range == train.domain_rand.friction_range
    assert play.domain_rand.actuators == train.domain_rand.actuators
    assert play.domain_rand.push_interval_s == train.domain_rand.push_interval_s
