"""ament_python package ftc_control (see package.xml for the ROS metadata)."""
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = "ftc_control"


class InstallAndCompile(install):
    """``install``, then numba's kernels compiled into the installed copy's cache
    (``python -m ftc_control.cli.warm`` run against the install), so that the first start of
    a node after ``colcon build`` finds them there (issue 25). FTC_NO_WARM=1 skips it; a
    failure only warns (the nodes then compile on their first start)."""

    def run(self):
        super().run()
        if os.environ.get("FTC_NO_WARM"):
            return
        lib = os.path.abspath(self.install_lib)
        env = dict(os.environ)
        # the installed share/ (config/, the ament index marker) for config_dir()
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(
            p for p in (os.path.abspath(self.install_data), env.get("AMENT_PREFIX_PATH")) if p)
        code = ("import sys; sys.path.insert(0, sys.argv[1]); import ftc_control, os; "
                "assert os.path.abspath(ftc_control.__file__).startswith(sys.argv[1]), "
                "ftc_control.__file__; from ftc_control.cli.warm import main; "
                "sys.exit(main([]))")
        proc = subprocess.run([sys.executable, "-c", code, lib], cwd=lib, env=env)
        if proc.returncode:
            print(f"warning: compiling numba's kernels into {lib} failed (exit "
                  f"{proc.returncode}); the nodes will compile them on their first start",
                  file=sys.stderr)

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
    cmdclass={"install": InstallAndCompile},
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
