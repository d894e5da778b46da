"""Loading a scenario YAML into its dataclasses, with errors that name file, key and cause.

Drake's `yaml_load_typed` does the conversion (it understands Drake's own schema types such
as `CameraConfig`, `!Rpy` and `!FovDegrees`); before it runs, a walk over the raw YAML checks
every key against the schema so that a mistake is reported as
`FILE: key 'a.b': expected ..., got ...` rather than a bare conversion error. Field metadata
(`min`, `max`, `choices`, `length`) give the ranges. `--set key=value` overrides are applied
to the raw YAML before the check, so they are checked the same way.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from vioquad_drake.core.errors import VioquadError


class ScenarioError(VioquadError):
    """A scenario (or a command line) that cannot be flown: one line naming the file, the key
    and the cause. Only for bad input; failures of a valid run have their types in
    core.errors."""


def field(default=None, *, default_factory=None, min=None, max=None, choices=None,
          length=None, doc: str = ""):
    """A dataclass field with range metadata for the checker."""
    meta = {"min": min, "max": max, "choices": choices, "length": length, "doc": doc}
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# ---- YAML with Drake's tags kept ------------------------------------------------------------

class Tagged:
    """A YAML node with a tag (`!Rpy`, `!FovDegrees`, ...), kept for the typed loader."""

    def __init__(self, tag, value):
        self.tag, self.value = tag, value


class _Loader(yaml.SafeLoader):
    pass


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
    return Tagged("!" + suffix, value)


_Loader.add_multi_constructor("!", _construct_tagged)


class _Dumper(yaml.SafeDumper):
    pass


def _represent_tagged(dumper, data):
    if isinstance(data.value, dict):
        return dumper.represent_mapping(data.tag, data.value)
    if isinstance(data.value, list):
        return dumper.represent_sequence(data.tag, data.value)
    return dumper.represent_scalar(data.tag, str(data.value))


_Dumper.add_representer(Tagged, _represent_tagged)


def _untag(value):
    return value.value if isinstance(value, Tagged) else value


# ---- the checker ----------------------------------------------------------------------------

def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin in (list, typing.List):
        (inner,) = typing.get_args(tp) or (typing.Any,)
        return f"a list of {_type_name(inner).removeprefix('a ').removeprefix('an ')}s"
    if dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__"):
        return f"a mapping ({getattr(tp, '__name__', tp)})"
    return str(tp)


def _got(value) -> str:
    return f"{value!r} ({type(value).__name__})"


def _check_value(tp, value, key: str, meta: dict, errors: list):
    if errors:
        return
    origin = typing.get_origin(tp)
    if origin is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and len(args) < len(typing.get_args(tp)):
            return
        if len(args) == 1:
            return _check_value(args[0], value, key, meta, errors)
        return  # unions of Drake schema types: the typed loader decides
    value = _untag(value) if not (dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__")) else value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            errors.append(f"key '{key}': expected a number, got {_got(value)}")
            return
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            errors.append(f"key '{key}': expected an integer, got {_got(value)}")
            return
    elif tp is bool:
        if not isinstance(value, bool):
            errors.append(f"key '{key}': expected true or false, got {_got(value)}")
            return
    elif tp is str:
        if not isinstance(value, str):
            errors.append(f"key '{key}': expected a string, got {_got(value)}")
            return
    elif origin in (list, typing.List):
        if not isinstance(value, list):
            errors.append(f"key '{key}': expected {_type_name(tp)}, got {_got(value)}")
            return
        if meta.get("length") is not None and len(value) != meta["length"]:
            errors.append(f"key '{key}': expected {meta['length']} values, got {len(value)}")
            return
        (inner,) = typing.get_args(tp) or (typing.Any,)
        for i, item in enumerate(value):
            _check_value(inner, item, f"{key}[{i}]", {k: meta.get(k) for k in ("min", "max")},
                         errors)
        return
    elif origin in (dict, typing.Dict, typing.Mapping):
        if not isinstance(value, dict):
            errors.append(f"key '{key}': expected a mapping, got {_got(value)}")
        return
    elif dataclasses.is_dataclass(tp):
        _check_mapping(tp, value, key, errors)
        return
    elif hasattr(tp, "__fields__"):
        _check_bound_schema(tp, value, key, errors)
        return
    lo, hi, choices = meta.get("min"), meta.get("max"), meta.get("choices")
    if choices is not None and value not in choices:
        errors.append(f"key '{key}': expected one of {list(choices)}, got {value!r}")
    elif lo is not None and value < lo:
        errors.append(f"key '{key}': expected a value >= {lo}, got {value!r}")
    elif hi is not None and value > hi:
        errors.append(f"key '{key}': expected a value <= {hi}, got {value!r}")


def _check_mapping(schema, data, prefix: str, errors: list):
    if isinstance(data, Tagged) or not isinstance(data, dict):
        where = f"key '{prefix}'" if prefix else "the file"
        errors.append(f"{where}: expected a mapping ({schema.__name__}), got {_got(_untag(data))}")
        return
    hints = typing.get_type_hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else str(name)
        if name not in fields:
            replaced = getattr(schema, "REPLACED_KEYS", {}).get(name)
            if replaced:
                errors.append(f"key '{key}' is no longer read: {replaced}")
                return
            near = [f for f in fields if f.lower() == str(name).lower() or f.startswith(str(name)[:4])]
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            errors.append(f"key '{key}': unknown key for {schema.__name__}{hint}; "
                          f"expected one of {sorted(fields)}")
            return
        _check_value(hints[name], value, key, dict(fields[name].metadata), errors)
        if errors:
            return


def _check_bound_schema(schema, data, key: str, errors: list):
    """Drake's bound schema structs: key names here, values by the typed loader itself."""
    names = [f.name for f in schema.__fields__]
    mapping = _untag(data)
    if not isinstance(mapping, dict):
        errors.append(f"key '{key}': expected a mapping ({schema.__name__}), got {_got(mapping)}")
        return
    unknown = [k for k in mapping if k not in names]
    if unknown:
        errors.append(f"key '{key}.{unknown[0]}': unknown key for {schema.__name__}; "
                      f"expected one of {sorted(names)}")
        return
    types = {f.name: f.type for f in schema.__fields__}
    for name, value in mapping.items():
        if types[name] in (float, int, bool, str):
            _check_value(types[name], value, f"{key}.{name}", {}, errors)
            if errors:
                return
    try:
        yaml_load_typed(schema=schema, data=yaml.dump(data, Dumper=_Dumper),
                        defaults=schema())
    except Exception as e:  # Drake raises RuntimeError / ValueError / TypeError here
        errors.append(f"key '{key}': {str(e).splitlines()[0]}")


# ---- overrides and loading --------------------------------------------------------------------

def apply_override(data: dict, assignment: str) -> None:
    """Apply `a.b.c=value` (value parsed as YAML) to the raw scenario mapping."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected key=value")
    key, text = assignment.split("=", 1)
    try:
        value = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"--set {key}: value {text!r} is not valid YAML ({e.problem})")
    node = data
    parts = key.strip().split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif isinstance(child, Tagged):
            child = child.value
        if not isinstance(child, dict):
            raise ScenarioError(f"--set {key}: '{part}' is not a mapping")
        node = child
    node[parts[-1]] = value


def load_typed(schema, path=None, text: str | None = None, overrides=(), defaults=None):
    """Load `path` (or `text`) into `schema`, checked; raises ScenarioError."""
    label = str(path) if path is not None else "<scenario>"
    if text is None:
        p = Path(path)
        if not p.is_file():
            raise ScenarioError(f"{label}: no such scenario file")
        text = p.read_text()
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark else ""
        raise ScenarioError(f"{label}: not valid YAML{where}: {getattr(e, 'problem', e)}")
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ScenarioError(f"{label}: expected a mapping at the top level")
    for assignment in overrides:
        try:
            apply_override(data, assignment)
        except ScenarioError as e:
            raise ScenarioError(f"{label}: {e}")
    errors: list = []
    _check_mapping(schema, data, "", errors)
    if errors:
        raise ScenarioError(f"{label}: {errors[0]}")
    try:
        result = yaml_load_typed(schema=schema, data=yaml.dump(data, Dumper=_Dumper),
                                 defaults=defaults if defaults is not None else schema())
    except Exception as e:
        raise ScenarioError(f"{label}: {str(e).splitlines()[0]}")
    validate = getattr(result, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as e:
            raise ScenarioError(f"{label}: {e}")
    return result


def list_default(*values):
    """A dataclass default_factory for a list field: each instance gets its own list."""
    return lambda: list(values)
