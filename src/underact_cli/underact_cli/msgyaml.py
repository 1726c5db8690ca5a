"""Messages to YAML and back, as `ros2 topic echo` / `ros2 topic pub` do (rosidl_runtime_py is
not among the PyPI wheels, so this is our own small converter).

- message_to_dict: fields in declaration order; nested messages as mappings; arrays and
  sequences as lists (truncated to `truncate_length` items, then '...', as ros2 does);
  bytes as lists of ints; strings cut at `truncate_length` characters with '...'.
- to_yaml: block style, keys in field order, floats as PyYAML writes them (ros2 uses PyYAML
  too, so `1.0`, `0.001`, `1.0e-10` look the same).
- set_message_fields: a mapping (parsed YAML) into a message, with ints widened to floats
  where the field is floating point; unknown fields and wrong types are errors that name the field.
"""
from __future__ import annotations

import array
import importlib
from collections import OrderedDict

import yaml

FLOAT_TYPES = {"float", "double", "float32", "float64"}
INT_TYPES = {"int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "byte", "char", "octet"}


class MessageTypeError(ValueError):
    """A type name that is not an installed message/service type, or a value that does not fit."""


def _type_class(type_name: str, kind: str):
    parts = type_name.split("/")
    if len(parts) == 2:            # pkg/Type, as ros2 also accepts
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise MessageTypeError(f"the passed {'message' if kind == 'msg' else 'service'} type is invalid: {type_name!r} "
                               f"(expected pkg/{kind}/Type)")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{kind}"), parts[2])
    except (ImportError, AttributeError):
        raise MessageTypeError(f"the {'message' if kind == 'msg' else 'service'} type {type_name!r} is not installed")


def get_message(type_name: str):
    return _type_class(type_name, "msg")


def is_message(value) -> bool:
    return hasattr(value, "get_fields_and_field_types") and hasattr(type(value), "_fields_and_field_types")


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(OrderedDict, lambda d, data: d.represent_mapping("tag:yaml.org,2002:map", data.items()))


def _value(value, truncate_length, no_arr, no_str):
    if is_message(value):
        return message_to_dict(value, truncate_length, no_arr, no_str)
    if isinstance(value, (bytes, bytearray)):
        value = list(value)
    if isinstance(value, str):
        if no_str:
            return "<string length: <" + str(len(value)) + ">>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray":
        if no_arr:
            return "<sequence type: , length: " + str(len(value)) + ">"
        items = list(value)
        cut = truncate_length is not None and len(items) > truncate_length
        items = [_value(v, truncate_length, no_arr, no_str) for v in items[:truncate_length if cut else None]]
        return items + ["..."] if cut else items
    if hasattr(value, "item") and not isinstance(value, (int, float, bool)):   # a numpy scalar
        return value.item()
    return value


def message_to_dict(msg, truncate_length=None, no_arr=False, no_str=False) -> OrderedDict:
    out = OrderedDict()
    for name in msg.get_fields_and_field_types():
        out[name] = _value(getattr(msg, name), truncate_length, no_arr, no_str)
    return out


def to_yaml(value, flow_style: bool = False) -> str:
    """YAML text of a message, a field's value or a plain value, as `ros2 topic echo` prints it."""
    if is_message(value):
        value = message_to_dict(value)
    else:
        value = _value(value, None, False, False)
    return yaml.dump(value, Dumper=_Dumper, default_flow_style=flow_style, allow_unicode=True, width=10**9,
                     sort_keys=False)


def echo_text(msg, field=None, truncate_length=128, no_arr=False, no_str=False, flow_style=False) -> str:
    """One message as `ros2 topic echo` prints it, without the '---' separator."""
    value = msg
    if field:
        for part in field.split("."):
            if not is_message(value) or part not in value.get_fields_and_field_types():
                raise MessageTypeError(f"invalid field {field!r}: {part!r} is not a field of "
                                       f"{type(value).__name__ if is_message(value) else 'a value'}")
            value = getattr(value, part)
    if is_message(value):
        data = message_to_dict(value, truncate_length, no_arr, no_str)
    else:
        data = _value(value, truncate_length, no_arr, no_str)
        if not isinstance(data, list):
            return (data if isinstance(data, str) else yaml.dump(data, Dumper=_Dumper).split("\n...")[0].strip()) + "\n"
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=flow_style, allow_unicode=True, width=10**9,
                     sort_keys=False)


def _convert(field_type: str, value, path: str):
    base = field_type.split("<")[0].split("[")[0]
    if base in FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MessageTypeError(f"field {path}: expected a number, got {value!r}")
        return float(value)
    if base in INT_TYPES:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MessageTypeError(f"field {path}: expected an integer, got {value!r}")
        return value
    if base == "boolean":
        if not isinstance(value, bool):
            raise MessageTypeError(f"field {path}: expected true or false, got {value!r}")
        return value
    if base in ("string", "wstring"):
        return value if isinstance(value, str) else str(value)
    return value


def set_message_fields(msg, values, path: str = ""):
    """Fill msg from a mapping; returns msg."""
    if values is None:
        return msg
    if not isinstance(values, dict):
        raise MessageTypeError(f"{path or 'the message'}: expected a mapping of fields, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        where = f"{path}.{name}" if path else str(name)
        if name not in fields:
            raise MessageTypeError(f"{type(msg).__name__} has no field {where!r} (fields: {', '.join(fields)})")
        field_type = fields[name]
        current = getattr(msg, name)
        if is_message(current):
            set_message_fields(current, value, where)
            continue
        is_sequence = field_type.endswith("]") or field_type.startswith("sequence<")
        if is_sequence:
            if not isinstance(value, list):
                raise MessageTypeError(f"field {where}: expected a list, got {value!r}")
            inner = field_type[len("sequence<"):-1].split(",")[0] if field_type.startswith("sequence<") \
                else field_type.split("[")[0]
            if "/" in inner:
                cls = get_message(inner if inner.count("/") == 2 else inner.replace("/", "/msg/"))
                items = [set_message_fields(cls(), v, f"{where}[{i}]") for i, v in enumerate(value)]
            else:
                items = [_convert(inner, v, f"{where}[{i}]") for i, v in enumerate(value)]
            try:
                setattr(msg, name, items)
            except (AssertionError, TypeError, ValueError) as exc:
                raise MessageTypeError(f"field {where}: {exc}")
            continue
        try:
            setattr(msg, name, _convert(field_type, value, where))
        except (AssertionError, TypeError, ValueError) as exc:
            raise MessageTypeError(f"field {where}: {exc}")
    return msg


def message_from_yaml(type_name: str, text: str):
    cls = get_message(type_name)
    try:
        values = yaml.safe_load(text) if text and text.strip() else {}
    except yaml.YAMLError as exc:
        raise MessageTypeError(f"the message values are not valid YAML: {str(exc).splitlines()[0]}")
    return set_message_fields(cls(), values)
