"""gtmbmf_ros: ament_python package, also installable with plain pip (see Makefile).

Data (config/, launch/, msg_schemas/) is installed into ``<prefix>/share/gtmbmf_ros/...``
both by colcon and by pip (data_files are relative to sys.prefix for a venv install);
the runtime finds it through ``gtmbmf_ros._paths.share_dir``.
"""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = "gtmbmf_ros"
HERE = os.path.dirname(os.path.abspath(__file__))


def _files(pattern):
    # relative to setup.py (setuptools rejects absolute data_files paths in wheels)
    return sorted(glob.glob(pattern, root_dir=HERE))


def _version():
    ns = {}
    with open(os.path.join(HERE, PACKAGE, "__init__.py"), encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("__version__"):
                exec(line, ns)  # noqa: S102 - one literal assignment
                return ns["__version__"]
    raise RuntimeError("no __version__ in gtmbmf_ros/__init__.py")


data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
]
for sub, pattern in (
    ("config", "config/*.yaml"),
    ("launch", "launch/*.py"),
    ("msg_schemas", "msg_schemas/*.yaml"),
):
    files = _files(pattern)
    if files:
        data_files.append((f"share/{PACKAGE}/{sub}", files))

setup(
    name=PACKAGE,
    version=_version(),
    packages=find_packages(exclude=["tests", "tests.*", "bench", "bench.*"]),
    package_data={PACKAGE: ["envs/*.xml"]},
    include_package_data=False,
    data_files=data_files,
    python_requires=">=3.10",
    # What the package needs; the exact tested versions of all of it are in constraints.txt,
    # which `make venv` applies to every pip call (a sourced ROS 2 keeps its own numpy/yaml).
    # NOT torch: a loose `torch` requirement makes pip pull the multi-GB CUDA build from
    # PyPI. The Makefile installs the pinned CPU build (torch==2.13.0) first, explicitly.
    # NOT rclpy: it comes from a sourced ROS 2 install or from the `ros-wheels` extra.
    install_requires=[
        "numpy",
        "pyyaml",
        "gymnasium[mujoco]==1.4.0",
        "mujoco==4.0.1",
        "matplotlib",
        "tqdm",
    ],
    extras_require={
        "ros-wheels": [
            "ros-jazzy-rclpy[fastrtps]==7.1.6",
            "ros-jazzy-common-interfaces==5.3.6",
        ],
        "bags": ["rosbags", "mcap"],
        # LunarLanderContinuous-v3 (config/lunar_lander.yaml): gymnasium's own extra, which
        # asks for Box2D 2.3.10 (wheels for CPython 3.10-3.13 on x86_64 Linux: nothing to
        # build) and pygame-ce (gymnasium.envs.box2d imports it even without rendering)
        "box2d": ["gymnasium[box2d]==1.4.0"],
        # tests only: mcap_ros2 reads the bags back independently of our reader; colcon
        # checks that the package builds as ament_python (tests/test_packaging.py);
        # pytest-xdist runs the suite on both cores (`make test TEST_JOBS=...`)
        "test": [
            "pytest",
            "pytest-timeout",
            "pytest-xdist",
            "mcap-ros2-support",
            "colcon-core",
            "colcon-ros",
            "colcon-package-information",
        ],
        # bench/sb3_compare.py. torch is pinned here because stable-baselines3 asks for
        # torch>=2.3: unpinned, a venv without torch would get the newest (CUDA) build.
        "bench": ["stable-baselines3", "torch==2.13.0"],
    },
    zip_safe=False,
    maintainer="gtmbmf_ros maintainers",
    maintainer_email="gtmbmf@example.com",
    description="Model-based / model-free RL on MuJoCo, split into ROS 2 nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = gtmbmf_ros.nodes.sim:main",
            "policy = gtmbmf_ros.nodes.policy:main",
            "learner = gtmbmf_ros.nodes.learner:main",
            "recorder = gtmbmf_ros.nodes.recorder:main",
            "evaluator = gtmbmf_ros.nodes.evaluator:main",
            "gtmbmf-launch = gtmbmf_ros.launch:main",
            "gtmbmf-train = gtmbmf_ros.core.trainer:main",
            "gtmbmf-bag = gtmbmf_ros.bagtool:main",
        ],
    },
)
