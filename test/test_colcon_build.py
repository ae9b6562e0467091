"""``colcon build`` of ftc_control into a temporary folder installs what ``ros2 run`` needs.

The package is built once per module, exactly as on a ROS 2 Jazzy machine (colcon-core with
colcon-ros's ``ament_python`` build type, no ``--symlink-install``), into ``tmp_path``. The
checks then look at the install the way ROS looks at it, not the way setup.py meant it:

- the install's ``setup.sh`` is sourced with ``sh`` and the resulting environment is used for
  everything that runs from the install, so the colcon hooks (AMENT_PREFIX_PATH, PYTHONPATH)
  are tested too;
- the package prefix is found by name with ``ament_index_python`` (what ``ros2 run`` uses),
  through the marker ``share/ament_index/resource_index/packages/ftc_control``;
- the executables are listed the way ``ros2 run`` lists them (executable files below
  ``<prefix>/lib/ftc_control``) and compared with the table in CONTRACT.md;
- the installed ``package.xml`` is parsed with catkin_pkg (the parser colcon and rosdep use);
- each script's shebang interpreter must import ``ftc_control`` from the install (not from the
  source tree or the editable install in the venv) and resolve the script's entry point;
- ``lib/ftc_control/ftc`` is started (``--help``, ``--version``).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "ftc_control"
# CONTRACT.md, "Executables"
EXECUTABLES = ("plant_simulator", "velocity_observer", "ftc_controller",
               "bag_recorder", "bag_player", "ftc")
# CONTRACT.md, "Parameter files", plus the UR10e observer file of the real-data evaluation
CONFIGS = ("ftc_state.yaml", "oftc1.yaml", "oftc2.yaml", "fidc.yaml", "ur10e_observer.yaml",
           "two_link.urdf", "oftc1_urdf.yaml", "panda_oftc1.yaml")
BUILD_TIMEOUT_S = 300.0
RUN_TIMEOUT_S = 60.0
# Environment that would make the build or the install depend on the caller's shell.
_LEAKY_VARS = ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH", "PYTHONPATH",
               "COLCON_DEFAULTS_FILE", "COLCON_HOME")

# Run with the interpreter named in a script's shebang, in the sourced install environment.
# Prints one JSON object: where ftc_control and its distribution come from, what
# ament_index_python says about the package, the executables as `ros2 run` lists them, and
# whether each console-script entry point can be loaded.
_PROBE = r"""
import importlib.metadata as md
import json
import os
import sys

from ament_index_python.packages import get_package_prefix, get_package_share_directory

import ftc_control

pkg = sys.argv[1]
prefix = get_package_prefix(pkg)
lib = os.path.join(prefix, "lib", pkg)
found = []
for dirpath, dirnames, filenames in os.walk(lib):
    dirnames[:] = [d for d in dirnames if d[0] not in "._"]
    for name in filenames:
        path = os.path.join(dirpath, name)
        if os.access(path, os.X_OK):
            found.append(os.path.relpath(path, lib))
dist = md.distribution(pkg)
loads = {}
for ep in dist.entry_points:
    if ep.group != "console_scripts":
        continue
    try:
        obj = ep.load()
        loads[ep.name] = "ok" if callable(obj) else "not callable: %r" % (obj,)
    except Exception as exc:
        loads[ep.name] = "%s: %s" % (type(exc).__name__, exc)
print(json.dumps({
    "module_file": ftc_control.__file__,
    "version": ftc_control.__version__,
    "dist_base": str(dist.locate_file("")),
    "dist_version": dist.version,
    "prefix": prefix,
    "share": get_package_share_directory(pkg),
    "executables": sorted(found),
    "entry_points": {ep.name: ep.value for ep in dist.entry_points
                     if ep.group == "console_scripts"},
    "loads": loads,
}))
"""


@dataclass
class Workspace:
    """A finished colcon build: install base, package prefix and the sourced environment."""

    root: Path
    install: Path
    prefix: Path
    env: dict[str, str]
    output: str
    probes: dict[str, dict] = field(default_factory=dict)

    def probe(self, interpreter: str) -> dict:
        """Run the probe with ``interpreter`` in the install environment (once per interpreter)."""
        if interpreter not in self.probes:
            proc = subprocess.run([interpreter, "-c", _PROBE, PACKAGE], env=self.env,
                                  cwd=self.root, capture_output=True, text=True,
                                  timeout=RUN_TIMEOUT_S)
            assert proc.returncode == 0, (
                f"probe with {interpreter} in the sourced install failed "
                f"(exit {proc.returncode}):\n{proc.stderr[-3000:]}")
            self.probes[interpreter] = json.loads(proc.stdout.strip().splitlines()[-1])
        return self.probes[interpreter]


def _find_colcon() -> Path | None:
    """colcon next to this interpreter (the venv's), else the one on PATH."""
    beside = Path(sys.executable).parent / "colcon"
    if beside.is_file() and os.access(beside, os.X_OK):
        return beside
    on_path = shutil.which("colcon")
    return Path(on_path) if on_path else None


def _clean_env(root: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _LEAKY_VARS}
    env["COLCON_HOME"] = str(root / "colcon_home")  # no user defaults.yaml or mixins
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _sourced_env(setup_sh: Path, base: dict[str, str]) -> dict[str, str]:
    """The environment after ``. setup.sh`` in a POSIX shell, as a user gets it."""
    marker = "--ftc-env-follows--"
    proc = subprocess.run(["sh", "-c", f'. "$1" && printf "%s" {marker} && env -0', "sh",
                           str(setup_sh)], env=base, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S)
    assert proc.returncode == 0 and marker in proc.stdout, (
        f"sourcing {setup_sh} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    env: dict[str, str] = {}
    for item in proc.stdout.split(marker, 1)[1].split("\0"):
        if "=" in item:
            key, value = item.split("=", 1)
            env[key] = value
    return env


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    """Build ftc_control with colcon into a fresh temporary folder (once per module)."""
    colcon = _find_colcon()
    if colcon is None:
        pytest.skip("colcon is not installed (colcon-core and colcon-ros are pinned in "
                    "requirements.txt: pip install -r requirements.txt)")
    root = tmp_path_factory.mktemp("colcon_ws")
    env = _clean_env(root)
    cmd = [str(colcon), "--log-base", str(root / "log"), "build",
           "--base-paths", str(REPO), "--packages-select", PACKAGE,
           "--build-base", str(root / "build"), "--install-base", str(root / "install"),
           "--event-handlers", "console_direct+"]
    try:
        proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True,
                              timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"colcon build did not finish within {BUILD_TIMEOUT_S:.0f} s: {cmd}")
    assert proc.returncode == 0, (
        f"colcon build failed (exit {proc.returncode}): {' '.join(cmd)}\n"
        f"--- stdout (tail) ---\n{proc.stdout[-4000:]}\n--- stderr (tail) ---\n"
        f"{proc.stderr[-4000:]}")
    install = root / "install"
    assert (install / "setup.sh").is_file(), f"colcon wrote no {install / 'setup.sh'}"
    return Workspace(root=root, install=install, prefix=install / PACKAGE,
                     env=_sourced_env(install / "setup.sh", env),
                     output=proc.stdout + proc.stderr)


def _shebang(script: Path) -> str:
    with script.open("rb") as f:
        first = f.readline().decode("utf-8", "replace").rstrip("\r\n")
    assert first.startswith("#!"), f"{script} starts with {first!r}, expected a '#!' line"
    return first[2:].strip()


def _is_under(path: str, parent: Path) -> bool:
    return Path(path).resolve().is_relative_to(parent.resolve())


def test_build_relies_on_no_colcon_fallback(workspace: Workspace) -> None:
    # colcon-ros installs the index marker and package.xml itself, with a WARNING, when
    # setup.py's data_files do not; that fallback is announced to go away, so the
    # package must not depend on it (nor cause any other colcon warning).
    warnings = [line for line in workspace.output.splitlines() if "WARNING:colcon" in line]
    assert not warnings, "colcon warned during the build:\n" + "\n".join(warnings)


def test_every_package_file_installed(workspace: Workspace) -> None:
    # find_packages() silently skips a folder without __init__.py, and `ftc` imports its
    # sub-commands lazily, so a module missing from the install would go unnoticed.
    def files(root: Path) -> set[str]:
        return {p.relative_to(root).as_posix() for p in root.rglob("*")
                if p.is_file() and p.suffix != ".pyc"
                and not any(part == "__pycache__" or part.startswith(".")
                            for part in p.relative_to(root).parts)}

    site = workspace.prefix / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}"
    installed = files(site / "site-packages" / PACKAGE)
    missing = files(REPO / PACKAGE) - installed
    assert not missing, f"not installed by colcon build: {sorted(missing)}"


def test_ament_index_marker_finds_the_package(workspace: Workspace) -> None:
    marker = workspace.prefix / "share/ament_index/resource_index/packages" / PACKAGE
    assert marker.is_file(), f"ament index marker missing: {marker}"
    assert str(workspace.prefix) in workspace.env.get("AMENT_PREFIX_PATH", "").split(os.pathsep), (
        f"sourcing setup.sh did not put {workspace.prefix} on AMENT_PREFIX_PATH "
        f"(got {workspace.env.get('AMENT_PREFIX_PATH')!r})")
    probe = workspace.probe(sys.executable)
    assert Path(probe["prefix"]) == workspace.prefix
    assert Path(probe["share"]) == workspace.prefix / "share" / PACKAGE


def test_package_xml_installed_under_share(workspace: Workspace) -> None:
    from catkin_pkg.package import parse_package

    installed = workspace.prefix / "share" / PACKAGE / "package.xml"
    assert installed.is_file(), f"{installed} missing"
    assert installed.read_bytes() == (REPO / "package.xml").read_bytes()
    pkg = parse_package(str(installed))
    assert pkg.name == PACKAGE
    assert pkg.package_format == 3
    assert pkg.get_build_type() == "ament_python"


def test_config_files_installed_under_share(workspace: Workspace) -> None:
    share = workspace.prefix / "share" / PACKAGE / "config"
    installed = {p.name for p in share.iterdir() if p.suffix in (".yaml", ".urdf")}
    missing = set(CONFIGS) - installed
    assert not missing, f"config files not installed under {share}: {sorted(missing)}"
    in_repo = {p.name for p in (REPO / "config").iterdir() if p.suffix in (".yaml", ".urdf")}
    assert in_repo <= installed, f"repo config files not installed: {sorted(in_repo - installed)}"
    for name in sorted(in_repo):
        assert (share / name).read_bytes() == (REPO / "config" / name).read_bytes(), name


def test_layouts_installed_under_share(workspace: Workspace) -> None:
    share = workspace.prefix / "share" / PACKAGE / "layouts"
    in_repo = sorted((REPO / "layouts").glob("*.*"))
    assert in_repo, "no layouts in the repository"
    for f in in_repo:
        assert (share / f.name).read_bytes() == f.read_bytes(), f"{f.name} not installed"


def test_executables_are_the_contract_table(workspace: Workspace) -> None:
    probe = workspace.probe(sys.executable)
    assert sorted(probe["executables"]) == sorted(EXECUTABLES), (
        "executables `ros2 run ftc_control` would list differ from CONTRACT.md")
    assert sorted(probe["entry_points"]) == sorted(EXECUTABLES)


@pytest.mark.parametrize("name", EXECUTABLES)
def test_executable_runs_from_the_install(workspace: Workspace, name: str) -> None:
    script = workspace.prefix / "lib" / PACKAGE / name
    assert script.is_file() and not script.is_symlink(), f"{script}: not a regular file"
    assert os.access(script, os.X_OK), f"{script} is not executable"
    interpreter = _shebang(script)
    assert Path(interpreter).is_absolute() and os.access(interpreter, os.X_OK), (
        f"{script}: shebang interpreter {interpreter!r} is not an executable absolute path")
    probe = workspace.probe(interpreter)
    site = workspace.prefix / "lib"
    assert _is_under(probe["module_file"], site), (
        f"{interpreter} imports ftc_control from {probe['module_file']}, "
        f"expected the install below {site}")
    assert _is_under(probe["dist_base"], site), (
        f"distribution metadata of {PACKAGE} comes from {probe['dist_base']}, "
        f"expected below {site}")
    assert probe["loads"].get(name) == "ok", (
        f"entry point {name} = {probe['entry_points'].get(name)!r} does not load: "
        f"{probe['loads'].get(name)}")


def test_ftc_starts_from_the_install(workspace: Workspace, ros_env: dict[str, str],
                                     tmp_path: Path) -> None:
    from catkin_pkg.package import parse_package

    env = dict(workspace.env, ROS_DOMAIN_ID=ros_env["ROS_DOMAIN_ID"],
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    script = workspace.prefix / "lib" / PACKAGE / "ftc"
    assert script.is_file(), f"{script} not installed"
    # `ros2 run` executes the file itself; do the same (cwd away from the source tree).
    helped = subprocess.run([str(script), "--help"], env=env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert helped.returncode == 0, f"ftc --help exit {helped.returncode}:\n{helped.stderr}"
    assert helped.stdout.startswith("usage: ftc"), helped.stdout[:500]
    assert "bag" in helped.stdout, f"sub-command 'bag' not in ftc --help:\n{helped.stdout}"

    version = subprocess.run([str(script), "--version"], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    xml_version = parse_package(str(workspace.prefix / "share" / PACKAGE / "package.xml")).version
    assert version.returncode == 0, f"ftc --version exit {version.returncode}:\n{version.stderr}"
    assert version.stdout.split() == [PACKAGE, xml_version], (
        f"ftc --version says {version.stdout.strip()!r}, package.xml says {xml_version}")
    probe = workspace.probe(sys.executable)
    assert probe["dist_version"] == xml_version, (
        f"setup.py version {probe['dist_version']} differs from package.xml {xml_version}")


def _numba_cache(tree: Path) -> dict[str, float]:
    return {str(p.relative_to(tree)): p.stat().st_mtime
            for ext in ("*.nbi", "*.nbc") for p in tree.rglob(ext)}


def test_numba_kernels_are_compiled_into_the_install(workspace: Workspace,
                                                     tmp_path: Path) -> None:
    """setup.py's install step (issue 25) compiled numba's kernels into the install: the cache
    is there, beside the installed modules, and loading everything the nodes and both loops
    load (the same warm-up, run again from the install) finds it all there: no file of the
    cache is added or rewritten."""
    lib = next((workspace.prefix / "lib").glob("python3*/site-packages")) / PACKAGE
    before = _numba_cache(lib)
    for kernel in ("simulation/__pycache__/compiled._loop-",
                   "observers/__pycache__/model_based.observer_advance-",
                   "dynamics/__pycache__/rigid_body.tree_rk4-",
                   "control/__pycache__/laws.ftc_accel-"):
        assert any(k.startswith("core/" + kernel) and k.endswith(".nbi") for k in before), (
            f"no numba cache of {kernel} in {lib}")
    again = subprocess.run([sys.executable, "-m", "ftc_control.cli.warm", "--quiet"],
                           env=dict(workspace.env, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
                           cwd=tmp_path, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    assert again.returncode == 0, again.stderr[-3000:]
    after = _numba_cache(lib)
    assert after == before, (f"compiled again from the install: "
                             f"{sorted(set(after.items()) ^ set(before.items()))[:10]}")
