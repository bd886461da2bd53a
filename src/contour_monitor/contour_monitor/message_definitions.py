"""Full ``ros2msg`` message definitions, laid out the way rosbag2 stores them in MCAP schemas.

rosbag2 (Jazzy: ``rosbag2_cpp::LocalMessageDefinitionSource``) stores, for each recorded type, the
type's own ``.msg`` file text followed by the text of every type it depends on, recursively. Each
dependency appears once (the first time it is met in a depth-first walk); the dependencies of one
definition are visited in lexicographic order of their names as written in the ``.msg`` file
(``std_msgs/Header``; an unqualified name gets the package of the file that uses it). Every
dependency is introduced by a newline, a line of 80 ``=`` and a line ``MSG: pkg/Type``.

The ``.msg`` files are looked up the way ament does it: ``<prefix>/share/<package>/msg/<Type>.msg``
for every prefix on ``AMENT_PREFIX_PATH``; when that is unset (a plain virtualenv with the ROS 2
PyPI wheels) the interpreter's own install prefixes are searched, because the wheels install
their ``share/`` tree there.

This module imports no rclpy.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import sysconfig
from pathlib import Path

__all__ = [
    "DEFINITION_DELIMITER",
    "MessageDefinitionNotFoundError",
    "full_message_definition",
    "message_dependencies",
    "normalize_type_name",
    "package_share_directories",
    "type_description_hash",
]

#: The line that separates two definitions in a full ``ros2msg`` text (without its newline).
DEFINITION_DELIMITER = "=" * 80

# Field types that are not messages (ROS 2 .msg built-in types).
_PRIMITIVE_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)

_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE_NAME_RE = re.compile(rf"^({_NAME})/(?:(msg)/)?({_NAME})$")
_MAX_DEPTH = 50


class MessageDefinitionNotFoundError(LookupError, ValueError):
    """No ``.msg`` definition could be found (or parsed) for a message type.

    The message names the type. It is a ``ValueError`` too, so callers validating user input can
    catch one exception class.
    """


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``; raise ``ValueError`` otherwise."""
    if not isinstance(type_name, str):
        raise ValueError(f"message type name must be a str, got {type_name!r}")
    match = _TYPE_NAME_RE.match(type_name)
    if match is None:
        raise ValueError(
            f"invalid message type name {type_name!r}: expected 'package/msg/Type' or 'package/Type'"
        )
    package, _, name = match.groups()
    return f"{package}/msg/{name}"


def _split(type_name: str) -> tuple[str, str]:
    package, _, name = normalize_type_name(type_name).split("/")
    return package, name


def _prefixes() -> list[Path]:
    """Install prefixes to search, in priority order, without duplicates."""
    candidates: list[str] = []
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    candidates.extend(p for p in ament.split(os.pathsep) if p)
    candidates.append(sysconfig.get_paths().get("data", ""))
    candidates.extend([sys.prefix, sys.exec_prefix, sys.base_prefix])
    seen: set[Path] = set()
    result: list[Path] = []
    for candidate in candidates:
        if not candidate:
            continue
        path = Path(candidate).resolve()
        if path not in seen:
            seen.add(path)
            result.append(path)
    return result


def package_share_directories(package: str) -> list[Path]:
    """Every existing ``<prefix>/share/<package>`` directory, highest priority first."""
    return [p / "share" / package for p in _prefixes() if (p / "share" / package).is_dir()]


def _find_interface_file(type_name: str, suffix: str) -> Path | None:
    package, name = _split(type_name)
    for share in package_share_directories(package):
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


@functools.cache
def _msg_text(type_name: str) -> str:
    path = _find_interface_file(type_name, ".msg")
    if path is None:
        package, _ = _split(type_name)
        searched = ", ".join(str(p / "share" / package / "msg") for p in _prefixes()) or "(nothing)"
        raise MessageDefinitionNotFoundError(
            f"no .msg definition found for message type {normalize_type_name(type_name)!r} "
            f"(searched {searched})"
        )
    # newline="" keeps the file's bytes as they are, as rosbag2 copies them.
    with path.open(encoding="utf-8", newline="") as f:
        return f.read()


def message_dependencies(type_name: str) -> list[str]:
    """Direct message-type dependencies of a type, as rosbag2 names and orders them.

    Names are as written in the ``.msg`` file (``pkg/Type`` or ``pkg/msg/Type``), unqualified names
    qualified with the file's own package, sorted, each once. Primitive types are left out.
    """
    package, _ = _split(type_name)
    deps: set[str] = set()
    for raw_line in _msg_text(type_name).splitlines():
        line = raw_line.strip()
        if not line or line.startswith("#"):
            continue
        # The first token is the type, possibly with a string bound and/or an array suffix:
        # "string<=8", "float64[3]", "Point[<=4]", "KeyValue[]".
        base = re.split(r"[<\[]", line.split(None, 1)[0], maxsplit=1)[0]
        if base in _PRIMITIVE_TYPES or not base:
            continue
        deps.add(base if "/" in base else f"{package}/{base}")
    return sorted(deps)


@functools.cache
def full_message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition text of ``type_name`` as rosbag2 writes it into an MCAP schema.

    ``type_name`` is ``pkg/msg/Type`` (or ``pkg/Type``). Raises ``MessageDefinitionNotFoundError``
    (a ``LookupError`` and ``ValueError``) naming the type if it or one of its dependencies has no
    ``.msg`` file, and ``ValueError`` for a malformed name.
    """
    root = normalize_type_name(type_name)
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionNotFoundError(
                f"maximum recursion depth reached resolving the definition of {root!r}"
            )
        try:
            text = _msg_text(normalize_type_name(name))
            deps = message_dependencies(name)
        except MessageDefinitionNotFoundError as exc:
            if normalize_type_name(name) == root:
                raise
            raise MessageDefinitionNotFoundError(f"cannot build the definition of {root!r}: {exc}") from None
        except ValueError as exc:
            raise MessageDefinitionNotFoundError(f"cannot build the definition of {root!r}: {exc}") from None
        parts = [text]
        for dep in deps:
            key = normalize_type_name(dep)
            if key in seen:
                continue
            seen.add(key)
            parts.append(f"\n{DEFINITION_DELIMITER}\nMSG: {dep}\n")
            parts.append(append(dep, depth - 1))
        return "".join(parts)

    return append(root, _MAX_DEPTH)


@functools.cache
def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash of ``type_name`` from its installed ``.json`` type description.

    Returns ``""`` if no type description is installed (rosbag2 records an empty string then).
    """
    root = normalize_type_name(type_name)
    path = _find_interface_file(root, ".json")
    if path is None:
        return ""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == root:
            return str(entry.get("hash_string", ""))
    return ""
