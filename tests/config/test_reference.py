"""docs/SCENARIO_REFERENCE.md: every scenario field has a doc, the file is what the generator
writes now, and the keys it lists are the schema's own, checked against Drake's dump of the
default scenario and against the loader (not against the generator's walk)."""

import dataclasses
import re
import typing
from pathlib import Path

import pytest
import yaml
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.sensors import CameraConfig

from vioquad_drake.config import reference
from vioquad_drake.config.scenario import Scenario, ScenarioError, scenario_from_text

REFERENCE = Path(__file__).resolve().parents[2] / "docs" / "SCENARIO_REFERENCE.md"
# | `key` | type | `default` or empty | ...
ROW = re.compile(r"^\| `([^`]+)` \| [^|]+ \| (?:`(.*?)`)? \|", re.M)


class _TagLoader(yaml.SafeLoader):
    """YAML with Drake's tags (`!Rpy {deg: ...}`) read as (tag, value) pairs."""


_TagLoader.add_multi_constructor("!", lambda loader, suffix, node: (
    "!" + suffix, loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.MappingNode) else loader.construct_scalar(node)))


def listed() -> dict:
    """key -> the default written in the reference (None for a section row)."""
    rows = ROW.findall(REFERENCE.read_text())
    assert len(rows) > 100, f"{REFERENCE} lists only {len(rows)} keys"
    keys = [k for k, _ in rows]
    assert len(keys) == len(set(keys)), "a key is listed twice"
    return {k: (yaml.load(d, Loader=_TagLoader) if d else None) for k, d in rows}


def dataclass_fields(schema, prefix=""):
    """(key, field) of every field of `schema` and of the dataclasses inside it."""
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        key = f"{prefix}.{f.name}" if prefix else f.name
        yield key, f
        tp = hints[f.name]
        if typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            yield from dataclass_fields(typing.get_args(tp)[0], key + "[]")
        elif dataclasses.is_dataclass(tp):
            yield from dataclass_fields(tp, key)


def test_every_scenario_field_has_a_doc():
    missing = [key for key, f in dataclass_fields(Scenario) if not f.metadata.get("doc", "")]
    assert not missing, f"scenario fields without a doc: {missing}"
    camera_missing = [f.name for f in CameraConfig.__fields__
                      if not reference.CAMERA_KEYS.get(f.name)]
    assert not camera_missing, f"CameraConfig keys without a meaning: {camera_missing}"


def test_reference_file_is_current():
    assert REFERENCE.read_text() == reference.render(), (
        f"{REFERENCE} is out of date: run `python -m vioquad_drake.config.reference --write`")


def test_listed_keys_and_defaults_are_the_schemas():
    rows = listed()
    dumped = yaml.load(yaml_dump_typed(Scenario()), Loader=_TagLoader)

    def lookup(key):
        node = dumped
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                return KeyError
            node = node[part]
        return node

    for key, default in rows.items():
        if "[]" in key:
            continue
        value = lookup(key)
        if value is KeyError:
            # Drake leaves an unset optional out of its dump: the loader must still know it.
            assert default is None and key.endswith(("center_x", "center_y")), (
                f"'{key}' is listed but not in the default scenario's dump")
            scenario_from_text("", [f"{key}=null"])
        elif default is not None:
            assert default == value, f"'{key}': listed default {default!r}, dump {value!r}"
        else:
            assert isinstance(value, dict), f"'{key}' is listed as a section but is a value"

    # Every key of the dump is listed (a value, or a section whose keys are listed).
    def walk(node, prefix):
        for name, value in node.items():
            key = f"{prefix}.{name}" if prefix else name
            assert key in rows, f"'{key}' is in the schema but not in the reference"
            if rows[key] is None:
                walk(value, key)
    walk(dumped, "")

    # Items of a list of mappings: one item with every listed key loads with those values.
    items = {}
    for key, default in rows.items():
        if "[]" in key:
            list_key, item_key = key.split("[].")
            items.setdefault(list_key, {})[item_key] = default
    assert items, "no list-of-mapping keys listed (faults.tag_occlusions)"
    for list_key, item in items.items():
        parts = list_key.split(".")
        data = item_data = [dict(item)]
        for part in reversed(parts):
            data = {part: data}
        loaded = scenario_from_text(yaml.safe_dump(data))
        obj = loaded
        for part in parts:
            obj = getattr(obj, part)
        assert {k: getattr(obj[0], k) for k in item} == item_data[0]


def test_the_loader_rejects_a_key_the_reference_does_not_list():
    # The check above trusts the loader to refuse unknown keys; make sure it does.
    rows = listed()
    assert "vehicle.rotors.max_thrust" in rows and "vehicle.rotors.max_thrust_n" not in rows
    with pytest.raises(ScenarioError, match="vehicle.rotors.max_thrust_n"):
        scenario_from_text("", ["vehicle.rotors.max_thrust_n=1.0"])
    with pytest.raises(ScenarioError, match="unknown key"):
        scenario_from_text("faults: {tag_occlusions: [{start: 0.0, finish: 1.0}]}")
