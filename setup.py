"""ament_python package ftc_control (see package.xml for the ROS metadata)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ftc_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.urdf")
                                           + glob("config/*.xml"))),
        (f"share/{PACKAGE}/config/two_link_mjcf", sorted(glob("config/two_link_mjcf/*"))),
        (f"share/{PACKAGE}/layouts", sorted(glob("layouts/*.json") + glob("layouts/*.xml"))),
    ],
    install_requires=["setuptools", "numpy", "scipy", "numba", "pyyaml", "matplotlib",
                      "mcap", "mcap-ros2-support", "rosbags", "zstandard", "pin",
                      "example-robot-data", "mujoco"],
    extras_require={"test": ["pytest", "mypy"]},
    zip_safe=True,
    maintainer="ftc_control developers",
    maintainer_email="ftc-control@example.org",
    description="Observer-based finite-time tracking control for robot manipulators "
                "without velocity measurement (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant_simulator = ftc_control.nodes.plant_simulator:main",
            "velocity_observer = ftc_control.nodes.velocity_observer:main",
            "ftc_controller = ftc_control.nodes.ftc_controller:main",
            "bag_recorder = ftc_control.nodes.bag_recorder:main",
            "bag_player = ftc_control.nodes.bag_player:main",
            "ftc = ftc_control.cli.main:console",
        ],
    },
)
