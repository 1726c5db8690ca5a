"""Complete ROS 2 message definitions in the `ros2msg` form rosbag2 stores in MCAP schemas.

The text of a type is its installed .msg file, unchanged (comments kept, as rosbag2 keeps
them), followed by every type it depends on, recursively, each after a two-line delimiter:
a line of 80 '=' and a line 'MSG: <pkg>/<Type>'.  Each dependency appears once, depth
first, in sorted order of the names found in each file.  Readers (mcap-ros2-support,
Foxglove, rosbag2 itself) rebuild the type from this text alone.
"""
from __future__ import annotations

import os

DELIMITER = "=" * 80

PRIMITIVE_TYPES = frozenset((
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring"))


class DefinitionError(LookupError):
    """A message type whose definition cannot be found or understood; the text says which."""


def split_type_name(type_name: str) -> tuple:
    """('sensor_msgs', 'msg', 'JointState') from 'sensor_msgs/msg/JointState' or 'sensor_msgs/JointState'."""
    parts = type_name.split("/")
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise DefinitionError(f"message type name {type_name!r} is not of the form pkg/msg/Type")


def _is_constant(line: str) -> bool:
    """'int32 FOO=1' or 'int32 FOO = 1' (a default value, 'int32 foo 1', has no '=')."""
    parts = line.split(None, 1)
    if len(parts) < 2 or "=" not in parts[1]:
        return False
    return len(parts[1].split("=", 1)[0].split()) == 1


def field_type_names(text: str, package: str) -> list:
    """Non-primitive field types of a .msg text, as 'pkg/Type', in order of appearance.

    Comments and constants are skipped; arrays ('[]', '[3]', '[<=5]') and bounded strings
    ('string<=10') are reduced to their element type; a bare 'Type' belongs to `package`.
    """
    found = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2 or _is_constant(line):
            continue
        base = tokens[0].split("[", 1)[0].split("<=", 1)[0]
        if base in PRIMITIVE_TYPES:
            continue
        if base == "Header":  # the one bare name the .msg format resolves outside the package
            base = "std_msgs/Header"
        if "/" not in base:
            base = f"{package}/{base}"
        if base not in found:
            found.append(base)
    return found


def _definition_path(package: str, subfolder: str, name: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError:
        raise DefinitionError(f"package {package!r} of message type {package}/{subfolder}/{name} is not installed")
    return os.path.join(share, subfolder, name + ".msg")


def read_definition(type_name: str) -> str:
    """The installed .msg text of one type, unchanged."""
    package, subfolder, name = split_type_name(type_name)
    path = _definition_path(package, subfolder, name)
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except OSError:
        raise DefinitionError(f"no message definition for {type_name} (looked for {path})")


def full_definition(type_name: str, reader=read_definition) -> str:
    """The complete ros2msg text of `type_name`: its own text, then each dependency once."""
    seen = set()

    def expand(name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionError(f"message type {type_name} nests deeper than 50 levels")
        package = split_type_name(name)[0]
        text = reader(name)
        for dependency in sorted(field_type_names(text, package)):
            if dependency in seen:
                continue
            seen.add(dependency)
            text += f"\n{DELIMITER}\nMSG: {dependency}\n" + expand(dependency, depth + 1)
        return text

    return expand(type_name, 0)


def first_field_is_header(type_name: str, reader=read_definition) -> bool:
    """True when the first field of the type is a std_msgs/Header (its CDR starts with the stamp);
    an unqualified `Header` is std_msgs/Header in any package, as rosidl reads it."""
    for line in reader(type_name).splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if _is_constant(line):
            continue  # constants take no space in the CDR
        base = line.split()[0]
        return base in ("Header", "std_msgs/Header", "std_msgs/msg/Header")
    return False
