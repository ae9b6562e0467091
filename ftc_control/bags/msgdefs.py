"""Message definitions for bags: ros2msg schema text, type hashes, type names.

A rosbag2 MCAP file stores, for each message type, the "complete message
definition" in ``ros2msg`` encoding: the type's own ``.msg`` text, then every
type it depends on (recursively), each after a two-line delimiter (80 ``=`` and
``MSG: pkg/Type``), the way rosbag2's ``LocalMessageDefinitionSource`` builds
it. The text comes from the ``.msg`` files of the installed interface packages
(``<prefix>/share/<pkg>/msg/<Type>.msg``), and, for types without an installed
``.msg`` file, from the ``rosbags`` type store of ROS 2 Jazzy.

The type hash (``RIHS01_...``) comes from the ``.json`` type description that
rosidl installs beside the ``.msg`` file, else from the ``rosbags`` type store.
"""
from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

from ftc_control.errors import FtcBagError

#: The delimiter line that precedes each dependency in a ros2msg text.
DELIMITER = "=" * 80

#: Field types that are not message types.
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def normalize_type_name(msgtype: str) -> str:
    """Return the ``pkg/msg/Type`` form of a message type name.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type`` or the old ``pkg/Type`` form (as in some rosbag2 bags).

    Returns
    -------
    str
        ``pkg/msg/Type``.

    Raises
    ------
    FtcBagError
        If the name has neither form.
    """
    parts = msgtype.split("/")
    if len(parts) == 2 and all(_NAME_RE.match(p) for p in parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(_NAME_RE.match(p) for p in parts):
        return msgtype
    raise FtcBagError(
        f"message type '{msgtype}': expected 'pkg/msg/Type' or 'pkg/Type'") from None


def _search_prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    seen: list[Path] = []
    for prefix in prefixes:
        if prefix not in seen:
            seen.append(prefix)
    return seen


def _interface_file(msgtype: str, suffix: str) -> Path | None:
    pkg, kind, name = normalize_type_name(msgtype).split("/")
    for prefix in _search_prefixes():
        candidate = prefix / "share" / pkg / kind / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def _field_types(text: str, package: str) -> list[str]:
    """Message types used by the fields of a ``.msg`` text, as written (sorted, unique).

    A type without a package (``Foo``) is qualified with ``package`` (``package/Foo``),
    as rosbag2 does; constants and primitive types are left out.
    """
    found: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        typ = line.split()[0]
        typ = typ.split("[", 1)[0].split("<=", 1)[0]
        if typ in PRIMITIVE_TYPES:
            continue
        if "/" not in typ:
            typ = f"{package}/{typ}"
        found.add(typ)
    return sorted(found)


@lru_cache(maxsize=None)
def _typestore():  # noqa: ANN202 - rosbags type, imported lazily
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _own_text(msgtype: str) -> str | None:
    path = _interface_file(msgtype, ".msg")
    if path is not None:
        return path.read_text(encoding="utf-8")
    return None


@lru_cache(maxsize=None)
def message_definition(msgtype: str) -> str:
    """Return the complete ros2msg definition of a message type.

    Parameters
    ----------
    msgtype : str
        Type name, ``pkg/msg/Type`` (or ``pkg/Type``).

    Returns
    -------
    str
        The type's ``.msg`` text followed by each dependency (sorted, each once),
        in the layout rosbag2 writes into MCAP schemas.

    Raises
    ------
    FtcBagError
        If no ``.msg`` file is installed for the type (or one of its
        dependencies) and the rosbags type store does not know it.
    """
    name = normalize_type_name(msgtype)
    root = _own_text(name)
    if root is None:
        store = _typestore()
        if name not in store.fielddefs:
            raise FtcBagError(
                f"message type '{msgtype}': no .msg file under "
                f"{', '.join(str(p / 'share') for p in _search_prefixes())} and not in the "
                "rosbags ROS2_JAZZY type store; cannot write its schema") from None
        return store.generate_msgdef(name, ros_version=2)[0]

    seen: set[str] = set()

    def expand(type_name: str, text: str, depth: int) -> str:
        if depth > 32:
            raise FtcBagError(f"message type '{msgtype}': dependency chain deeper than 32")
        out = text
        package = normalize_type_name(type_name).split("/")[0]
        for dep in _field_types(text, package):
            key = normalize_type_name(dep)
            if key in seen:
                continue
            seen.add(key)
            dep_text = _own_text(key)
            if dep_text is None:
                raise FtcBagError(
                    f"message type '{msgtype}': its dependency '{dep}' has no installed .msg "
                    "file") from None
            out += f"\n{DELIMITER}\nMSG: {dep}\n" + expand(key, dep_text, depth + 1)
        return out

    return expand(name, root, 0)


@lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """Return the RIHS01 type hash of a message type.

    Parameters
    ----------
    msgtype : str
        Type name, ``pkg/msg/Type`` (or ``pkg/Type``).

    Returns
    -------
    str
        ``RIHS01_<64 hex digits>`` from the installed type description, else
        computed by the rosbags type store, else ``""`` (unknown).
    """
    name = normalize_type_name(msgtype)
    path = _interface_file(name, ".json")
    if path is not None:
        try:
            description = json.loads(path.read_text(encoding="utf-8"))
            for entry in description.get("type_hashes", []):
                if entry.get("type_name") == name:
                    return str(entry["hash_string"])
        except (ValueError, KeyError, TypeError):
            pass
    store = _typestore()
    if name in store.fielddefs:
        return store.hash_rihs01(name)
    return ""


def split_definition(text: str, msgtype: str) -> list[tuple[str, str]]:
    """Split a complete ros2msg definition into ``(type name, .msg text)`` pairs.

    Parameters
    ----------
    text : str
        Schema text as stored in an MCAP file (ros2msg encoding).
    msgtype : str
        Name of the top-level type.

    Returns
    -------
    list of (str, str)
        The top-level type first, then each dependency; names in ``pkg/msg/Type`` form.
    """
    parts: list[tuple[str, str]] = []
    name = normalize_type_name(msgtype)
    lines: list[str] = []
    it = iter(text.splitlines())
    for line in it:
        if line.strip() == DELIMITER:
            header = next(it, "")
            if header.startswith("MSG:"):
                parts.append((name, "\n".join(lines)))
                name = normalize_type_name(header[4:].strip())
                lines = []
                continue
            raise FtcBagError(
                f"message definition of '{msgtype}': expected 'MSG: pkg/Type' after the "
                f"delimiter, got '{header[:40]}'") from None
        lines.append(line)
    parts.append((name, "\n".join(lines)))
    return parts
