"""The package's layers: docs/architecture.md's table is the rule, and every import obeys it.

The table (after the ``<!-- layers: ... -->`` marker) lists each folder of ``ftc_control``
with the folders it may import. This test parses it, then every ``import`` of every module
(those inside functions too): an import of a folder not in its row's list fails, as does a
folder the table does not list (or a row with no folder), and rclpy or a ROS message package
imported in a folder whose row does not list ``rclpy`` (only ``nodes/`` and ``cli/`` do).
"""
from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ftc_control"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
MARKER = "<!-- layers:"


def ros_package(top: str) -> bool:
    """Whether a top-level package is rclpy or generated ROS interfaces."""
    return top == "rclpy" or top.startswith("rosidl") or bool(re.search(r"_(msgs|interfaces)$", top))


@dataclass(frozen=True)
class Row:
    folder: str
    allowed: frozenset[str]
    ros: bool = False     #: rclpy and ROS message packages allowed


def parse_table(text: str) -> list[Row]:
    """The rows of the layer table: folder, and the folders it may import.

    ``everything above``: every row before this one; ``everything``: every row. ``rclpy``
    in the list is not a folder: it allows rclpy and the ROS message packages.
    """
    start = text.index(MARKER)
    lines = text[start:].splitlines()[1:]
    raw: list[tuple[str, list[str]]] = []
    for line in lines:
        if not line.startswith("|"):
            if raw:
                break
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] in ("folder", "") or set(cells[0]) <= {"-"}:
            continue
        if len(cells) != 3:
            raise ValueError(f"layer table row {line!r}: expected 3 cells, got {len(cells)}")
        folder = cells[0].strip("`")
        allowed = [a.strip().strip("`") for a in cells[2].split(",") if a.strip()]
        raw.append((folder, allowed))
    rows = []
    for i, (folder, allowed) in enumerate(raw):
        names: set[str] = set()
        for a in allowed:
            if a == "everything above":
                names.update(f for f, _ in raw[:i])
            elif a == "everything":
                names.update(f for f, _ in raw)
            elif a != "rclpy":
                names.add(a)
        rows.append(Row(folder, frozenset(names), "rclpy" in allowed))
    return rows


def folder_of(path: Path, package: Path = PACKAGE) -> str:
    """The table's name of the folder holding a module file: ``core/dynamics/``, or the file
    name for a module at the package's top level (``errors.py``)."""
    rel = path.relative_to(package)
    if len(rel.parts) == 1:
        return rel.name
    return "/".join(rel.parts[:-1]) + "/"


def module_file(dotted: str, package: Path = PACKAGE) -> Path | None:
    """The file of ``ftc_control.a.b`` (a module or a package's ``__init__.py``), if any."""
    parts = dotted.split(".")[1:]
    base = package.joinpath(*parts)
    if base.is_dir() and (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def imports_of(path: Path, package: Path = PACKAGE) -> list[tuple[int, str]]:
    """Every module a file imports (line, dotted name): ``from X import y`` is ``X.y`` when
    that is a module of the package (X itself, its parent package, comes with it), else X."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = ["ftc_control", *path.relative_to(package).with_suffix("").parts]
    if here[-1] == "__init__":
        here = here[:-1]
        pkg = here
    else:
        pkg = here[:-1]
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names
                    if mod.split(".")[0] == "ftc_control"
                    and module_file(f"{mod}.{a.name}", package) is not None]
            if len(subs) < len(node.names):
                out.append((node.lineno, mod))
            out.extend((node.lineno, m) for m in subs)
    return out


def violations(rows: list[Row], package: Path = PACKAGE) -> list[str]:
    """What breaks the table, one line each (empty: the layers hold)."""
    by_folder = {r.folder: r for r in rows}
    bad: list[str] = []
    files = sorted(p for p in package.rglob("*.py") if "__pycache__" not in p.parts)
    present = {folder_of(p, package) for p in files}
    for f in sorted(present - set(by_folder)):
        bad.append(f"folder {f} is not in the layer table")
    for f in sorted(set(by_folder) - present):
        bad.append(f"the layer table lists {f}, which holds no module")
    for p in files:
        src = folder_of(p, package)
        row = by_folder.get(src)
        if row is None:
            continue
        for line, mod in imports_of(p, package):
            top = mod.split(".")[0]
            where = f"{p.relative_to(package.parent)}:{line}"
            if ros_package(top) and not row.ros:
                bad.append(f"{where} imports {mod}: no ROS imports below nodes/ ({src})")
            if top != "ftc_control":
                continue
            target = module_file(mod, package)
            if target is None:
                if mod == "ftc_control":
                    target = package / "__init__.py"
                else:
                    bad.append(f"{where} imports {mod}, which is not a module of the package")
                    continue
            dst = folder_of(target, package)
            if dst != src and dst not in row.allowed:
                allowed = ", ".join(sorted(row.allowed)) or "nothing of the package"
                bad.append(f"{where} imports {mod} ({dst}): {src} may import {allowed}")
    return bad


def test_the_layer_table_holds_for_every_import():
    rows = parse_table(ARCHITECTURE.read_text())
    assert len(rows) >= 10, "the layer table of docs/architecture.md was not found whole"
    assert violations(rows) == []


# --- the check itself catches what it should ---------------------------------------------

TABLE = """
<!-- layers: test -->
| folder | owns | may import |
|---|---|---|
| `__init__.py` | version | |
| `errors.py` | errors | |
| `low/` | the bottom | `errors.py` |
| `mid/` | the middle | `errors.py`, `low/` |
| `side/` | a sibling of mid | `errors.py`, `low/` |
| `top/` | the shell | everything above, rclpy |
"""


def make_package(tmp: Path, files: dict[str, str]) -> Path:
    pkg = tmp / "ftc_control"
    for rel, text in {"__init__.py": "", "errors.py": "", "low/__init__.py": "",
                      "low/a.py": "", "mid/__init__.py": "", "mid/b.py": "",
                      "side/__init__.py": "", "side/c.py": "", "top/__init__.py": "",
                      "top/d.py": "", **files}.items():
        f = pkg / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return pkg


@pytest.mark.parametrize("files, expected", [
    ({}, None),
    ({"mid/b.py": "from ftc_control.low.a import x\nfrom ftc_control import errors\n"}, None),
    ({"top/d.py": "import rclpy\nfrom ftc_control.mid import b\n"}, None),
    ({"mid/b.py": "from .b2 import y\n", "mid/b2.py": ""}, None),
    ({"low/a.py": "from ftc_control.mid.b import y\n"},
     "low/a.py:1 imports ftc_control.mid.b (mid/): low/ may import errors.py"),
    ({"low/a.py": "def f():\n    from ftc_control.mid import b\n"},
     "low/a.py:2 imports ftc_control.mid.b (mid/)"),
    ({"mid/b.py": "from ..side import c\n"},
     "mid/b.py:1 imports ftc_control.side.c (side/): mid/ may import errors.py, low/"),
    ({"mid/b.py": "import rclpy.node\n"}, "no ROS imports below nodes/ (mid/)"),
    ({"low/a.py": "from sensor_msgs.msg import JointState\n"}, "imports sensor_msgs.msg"),
    ({"extra/__init__.py": ""}, "folder extra/ is not in the layer table"),
    ({"mid/b.py": "from ftc_control.nowhere import z\n"}, "not a module of the package"),
])
def test_the_check_catches_each_kind_of_break(tmp_path, files, expected):
    pkg = make_package(tmp_path, files)
    bad = violations(parse_table(TABLE), pkg)
    if expected is None:
        assert bad == []
    else:
        assert any(expected in b for b in bad), bad


def test_a_listed_folder_that_is_gone_is_named(tmp_path):
    pkg = make_package(tmp_path, {})
    rows = parse_table(TABLE + "")
    rows.append(Row("gone/", frozenset()))
    assert "the layer table lists gone/, which holds no module" in violations(rows, pkg)


def test_everything_above_means_the_rows_before():
    rows = {r.folder: r.allowed for r in parse_table(TABLE)}
    assert rows["top/"] == {"__init__.py", "errors.py", "low/", "mid/", "side/"}
    assert rows["side/"] == {"errors.py", "low/"}
    assert rows["errors.py"] == frozenset()
