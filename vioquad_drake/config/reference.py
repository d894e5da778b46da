"""The scenario reference, docs/SCENARIO_REFERENCE.md, generated from the scenario's dataclasses.

    python -m vioquad_drake.config.reference            # print it
    python -m vioquad_drake.config.reference --write    # rewrite docs/SCENARIO_REFERENCE.md

Every field of `Scenario` and of the dataclasses inside it is one row: its key path, type,
default, range (the `min`, `max`, `choices` and `length` metadata of `loader.field`) and its
`doc`. Drake's `CameraConfig` is not ours to annotate, so its keys' meanings for this project
are `CAMERA_KEYS` below. A field without a doc is an error, not an empty cell.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.sensors import CameraConfig

from vioquad_drake.config.scenario import Scenario

REFERENCE_PATH = Path("docs") / "SCENARIO_REFERENCE.md"   # relative to the checkout

# What each key of Drake's CameraConfig does here (cameras are built by vehicle/sensors.py).
CAMERA_KEYS = {
    "width": "image width, px",
    "height": "image height, px",
    "focal": "focal lengths in px, `{x: fx, y: fy}`, or `!FovDegrees {x: ..., y: ...}`",
    "center_x": "principal point u, px; unset: width / 2 - 0.5 (top-left pixel centre is 0)",
    "center_y": "principal point v, px; unset: height / 2 - 0.5",
    "clipping_near": "nearest rendered distance, m",
    "clipping_far": "farthest rendered distance, m",
    "z_near": "depth range; unused (no depth image is rendered)",
    "z_far": "depth range; unused",
    "X_PB": "pose of the camera body on the vehicle body B (base_frame is ignored)",
    "X_BC": "optical frame C in the camera body; the mount is X_PB X_BC",
    "X_BD": "depth sensor pose; unused",
    "renderer_name": "the VTK render engine (cameras naming the same one share it)",
    "renderer_class": "ignored: the project adds its own VTK engine, lit from the world",
    "background": "ignored: the sky colour is the project's render engine's",
    "name": "a label; systems are named by the camera's role (down, stereo_left, ...)",
    "fps": "frame rate, Hz",
    "capture_offset": "time of the first frame, s",
    "output_delay": "0: synchronous; in (0, 1/fps): rendered on a worker thread, the image "
                    "appears this late (one camera at most, no camera faults)",
    "rgb": "must be true: colour images are rendered",
    "depth": "must be false",
    "label": "must be false",
    "show_rgb": "Drake's window showing the rendered images; leave false",
    "do_compress": "unused (nothing is sent over LCM)",
    "lcm_bus": "unused (nothing is sent over LCM)",
}


@dataclasses.dataclass
class Row:
    key: str
    type: str
    default: str       # YAML flow text, or "" for a section
    range: str
    doc: str


@dataclasses.dataclass
class Section:
    key: str           # "" for the top level; "a.b[]" for the items of a list
    title: str
    intro: str
    rows: list


# ---- formatting -------------------------------------------------------------------------------

def _number(x) -> str:
    if isinstance(x, float) and math.isclose(x, math.pi / 8):
        return "pi/8"
    if isinstance(x, float) and math.isclose(x, math.pi / 2):
        return "pi/2"
    return _flow(x)


def _flow(value) -> str:
    """YAML flow text of a value: scalars as PyYAML writes them, so that they read back."""
    if isinstance(value, _Tagged):
        return f"{value.tag} {_flow(value.value)}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    text = yaml.safe_dump(value, default_flow_style=True, width=1000).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (list, typing.List):
        (inner,) = typing.get_args(tp)
        return f"list[{_type_name(inner)}]"
    if origin is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        names = " or ".join(_type_name(a) for a in args)
        return names + (" or null" if len(args) < len(typing.get_args(tp)) else "")
    return getattr(tp, "__name__", str(tp))


def _range(meta: dict, is_list: bool = False) -> str:
    parts = []
    each = "each " if is_list else ""
    if meta.get("choices") is not None:
        parts.append("one of " + ", ".join(f"`{_flow(c)}`" for c in meta["choices"]))
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and hi is not None:
        parts.append(f"{each}in [{_number(lo)}, {_number(hi)}]")
    elif lo is not None:
        parts.append(f"{each}>= {_number(lo)}")
    elif hi is not None:
        parts.append(f"{each}<= {_number(hi)}")
    if meta.get("length") is not None:
        parts.append(f"{meta['length']} values")
    return "; ".join(parts)


def _sentence(text: str) -> str:
    text = " ".join(text.split())
    if not text:
        return ""
    return text[0].upper() + text[1:] + ("" if text.endswith(".") else ".")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


# ---- the walk ---------------------------------------------------------------------------------

class _Tagged:
    def __init__(self, tag, value):
        self.tag, self.value = tag, value


class _TagLoader(yaml.SafeLoader):
    pass


_TagLoader.add_multi_constructor("!", lambda loader, suffix, node: _Tagged(
    "!" + suffix, loader.construct_mapping(node, deep=True) if isinstance(node, yaml.MappingNode)
    else loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode)
    else loader.construct_scalar(node)))


def _dataclass_of(tp):
    """The dataclass of a field's type, or of the items of a list-typed field."""
    if dataclasses.is_dataclass(tp):
        return tp, False
    if typing.get_origin(tp) in (list, typing.List):
        (inner,) = typing.get_args(tp)
        if dataclasses.is_dataclass(inner):
            return inner, True
    return None, False


def _camera_section(key: str, camera: CameraConfig, doc: str) -> Section:
    dumped = yaml.load(yaml_dump_typed(camera), Loader=_TagLoader)
    rows = []
    for f in CameraConfig.__fields__:
        if f.name not in CAMERA_KEYS:
            raise ValueError(f"CameraConfig.{f.name} has no entry in reference.CAMERA_KEYS")
        default = _flow(dumped[f.name]) if f.name in dumped else "null"
        rows.append(Row(f"{key}.{f.name}", _type_name(f.type), default, "", CAMERA_KEYS[f.name]))
    return Section(key, "Drake CameraConfig", _sentence(doc) + " Drake's `CameraConfig` "
                   "(pydrake.systems.sensors); poses take `!Rpy {deg: [...]}` rotations.", rows)


def _sections(schema, instance, prefix: str, title: str, intro: str, out: list) -> None:
    hints = typing.get_type_hints(schema)
    rows, children = [], []
    for f in dataclasses.fields(schema):
        key = f"{prefix}.{f.name}" if prefix else f.name
        doc = (f.metadata or {}).get("doc", "")
        if not doc:
            raise ValueError(f"scenario key '{key}' ({schema.__name__}.{f.name}) has no doc")
        tp, value = hints[f.name], getattr(instance, f.name)
        inner, is_list = _dataclass_of(tp)
        if tp is CameraConfig:
            rows.append(Row(key, "CameraConfig", "", "", doc))
            children.append(lambda key=key, value=value, doc=doc:
                            out.append(_camera_section(key, value, doc)))
        elif inner is not None and not is_list:
            rows.append(Row(key, inner.__name__, "", "", doc))
            children.append(lambda key=key, inner=inner, value=value, doc=doc: _sections(
                inner, value, key, inner.__name__, doc, out))
        else:
            is_list_type = typing.get_origin(tp) in (list, typing.List)
            rows.append(Row(key, _type_name(tp), _flow(value),
                            _range(f.metadata or {}, is_list_type), doc))
            if inner is not None:
                children.append(lambda key=key, inner=inner, doc=doc: _sections(
                    inner, inner(), key + "[]", inner.__name__,
                    f"each item of `{key}` ({doc})", out))
    class_doc = (schema.__doc__ or "").strip()
    generated = class_doc.startswith(schema.__name__ + "(")   # dataclass's own signature
    intro = _sentence(intro)
    if class_doc and not generated:
        intro = f"{intro} {_sentence(class_doc.split(chr(10) + chr(10))[0])}".strip()
    out.append(Section(prefix, title, intro, rows))
    for child in children:
        child()


def sections() -> list:
    out: list = []
    _sections(Scenario, Scenario(), "", "Scenario", "", out)
    return out


HEADER = """\
# Scenario reference

<!-- Generated from the field docs of vioquad_drake/config/scenario.py by
     `python -m vioquad_drake.config.reference --write`. Do not edit: change a field's `doc`
     and regenerate; tests/config/test_reference.py fails while this file is out of date. -->

Every key a scenario file may set, with its default. A scenario is YAML read into the
dataclasses of `vioquad_drake/config/scenario.py` (Drake's `yaml_load_typed`); a key left out
keeps its default, `--set key=value` overrides one from the command line, and an unknown key,
a wrong type or a value outside its range stops the run with one line naming the file and the
key. Units are SI and angles radians, except inside Drake's own types (`!Rpy {deg: [...]}`,
`!FovDegrees`). Frames (W, B, C, A) are those of [docs/DESIGN.md](DESIGN.md#frames).
"""


def render() -> str:
    parts = [HEADER]
    for s in sections():
        heading = f"`{s.key}`" if s.key else "Top level"
        parts.append(f"\n## {heading} ({s.title})\n")
        if s.intro:
            parts.append(f"\n{s.intro}\n")
        parts.append("\n| key | type | default | range | meaning |\n|---|---|---|---|---|\n")
        for r in s.rows:
            default = f"`{r.default}`" if r.default else ""
            parts.append(f"| `{r.key}` | {r.type} | {_cell(default)} | {_cell(r.range)} | "
                         f"{_cell(r.doc)} |\n")
    return "".join(parts)


def checkout_root() -> Path:
    """The repository this module sits in (a checkout: --write needs its docs/ folder)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "docs").is_dir():
        raise SystemExit(f"error: {root} has no docs/ folder: --write works in a checkout; "
                         "print to stdout instead")
    return root


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true",
                        help=f"rewrite {REFERENCE_PATH} in the checkout instead of printing")
    args = parser.parse_args(argv)
    text = render()
    if args.write:
        path = checkout_root() / REFERENCE_PATH
        path.write_text(text)
        print(f"wrote {path}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
