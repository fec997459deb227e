"""Shared fixtures. Newton runs on the CPU through Warp's CPU backend; envs are small (1-4 worlds)."""

import os

import pytest

os.environ.setdefault("WARP_QUIET", "1")


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true",
                     help="also run the tests marked slow (minutes each on a CPU; not in CI, see docs/sysid.md)")


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` are skipped unless ``--runslow``: the suite stays within CI's time budget."""
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if item.get_closest_marker("slow") is not None:
            item.add_marker(skip)


def load_benchmark(name: str):
    """The module of ``benchmarks/<name>.py`` (the scripts are not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def small_reach_cfg(num_envs=2, **swing):
    """anymal_reach config shrunk for tests: few envs, flat-ish floor, no pushes; ``swing`` overrides fields of the
    swing command's config."""
    import dataclasses

    from legged_badminton.envs import get_task

    cfg = get_task("anymal_reach").env_cfg()
    cfg.num_envs = num_envs
    cfg.domain_rand.push_interval_s = None
    cfg.log_interval = 1  # statistics emitted every step (the tests read them right after the event)
    cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], **swing)
    return cfg


@pytest.fixture(scope="module")
def reach_env():
    from legged_badminton.envs import get_task

    env = get_task("anymal_reach").env_class(small_reach_cfg(num_envs=3), device="cpu")
    yield env
    env.close()
