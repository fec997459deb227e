from setuptools import find_packages, setup

# The pinned stack (DEVELOPERS.md). torch==2.13.0 resolves to the CPU wheel on the dev/CI machines.
INSTALL_REQUIRES = [
    "torch==2.13.0",
    "warp-lang==1.19.0",
    "newton==1.8.0",
    "mujoco[sysid]==3.17.0",  # the sysid extra: mujoco.sysid (the baseline fit) imports colorama, plotly, ...
    "mujoco-warp==3.17.0",
    "rsl-rl-lib==5.5.1",
    "numpy",
    "scipy",
    "gymnasium>=1.1",  # legged_badminton.envs.gym: the tasks in its registry (AutoresetMode, vector entry points)
    "opencv-python-headless",
    "rerun-sdk>=0.46",  # playback (rr.set_sinks, chunk batcher config; tests read .rrd with rerun.chunk)
    "cma",
    "matplotlib",
    "tensorboard",
    "onnx",
    "onnxscript",
    "tqdm",  # progress bars of play / evaluate
    "pyyaml",  # a run's params/*.yaml
    "gitpython",  # a run's git state (rsl-rl's logger also needs it)
    "onnxruntime",  # the deployment path (legged_badminton.deploy, examples/deploy_policy.py)
]

# Console commands beside `python legged_badminton/train.py` etc.; each target returns the exit code.
CONSOLE_SCRIPTS = [
    "lb-train = legged_badminton.train:cli",
    "lb-play = legged_badminton.play:cli",
    "lb-evaluate = legged_badminton.evaluate:cli",
    "lb-perception = legged_badminton.perception.__main__:main",
    "lb-sysid = legged_badminton.sysid.__main__:main",
]

setup(
    name="legged_badminton",
    version="0.1.0",
    description="Whole-body RL for badminton with legged manipulators on Newton (Warp)",
    packages=find_packages(include=["legged_badminton", "legged_badminton.*"]),
    python_requires=">=3.11",
    install_requires=INSTALL_REQUIRES,
    extras_require={"test": ["pytest", "pytest-timeout", "pytest-xdist"]},
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
    include_package_data=True,
    # shipped perception data: default noise-model coefficients and the documented synthetic calibration set
    package_data={"legged_badminton.perception": ["data/*.json", "data/*.npz"]},
)
