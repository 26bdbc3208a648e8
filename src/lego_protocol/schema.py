"""The wire format as data: every message's fields, types, units, array shapes and allowed values,
the envelope, the keys and who publishes on each. Generated from the message dataclasses (their
field comments are the descriptions), committed as docs/protocol.schema.json, and checked by
`validate`, which reads nothing but the schema, so an agent in another language can do the same.

    python -m lego_protocol.schema > docs/protocol.schema.json
"""
from __future__ import annotations

import dataclasses
import inspect
import io
import json
import tokenize
import types
import typing

import msgpack
import numpy as np

from lego_protocol import codec, messages as m, snapshot as s
from lego_protocol.camera import CameraModel
from lego_protocol.keys import KEYS, PREFIX, PUBLISHED_BY
from lego_protocol.tracks import TRACKS

# a field's unit is its name's suffix (the project's convention); arrays and the rest say it here
SUFFIX_UNITS = (("_mps2", "m/s^2"), ("_mps", "m/s"), ("_rad", "rad"), ("_ms", "ms"), ("_px", "px"), ("_s", "s"),
                ("_m", "m"))
FIELD_UNITS = {"region": "m", "footprint": "m", "centre": "m", "K": "px",
               "T_cam_from_ego": "m (the translation column; the rotation has none)"}
VALUES = {
    ("Observation", "image_encoding"): m.IMAGE_ENCODINGS,
    ("Observation", "track"): TRACKS,
    ("Plan", "turn"): m.TURNS,
    ("Snapshot", "next_turn"): m.TURNS,
    ("Status", "sender"): ("sim", "agent"),
    ("Status", "state"): ("ready", "running", "done"),
    ("Status", "track"): ("",) + TRACKS,
    ("Progress", "state"): ("running", "finished", "done"),
    ("GoalHint", "mode"): ("stop", "pass", "slow"),
    ("Obstacle", "cls"): ("car", "van", "bus", "bike", "pedestrian"),
    ("Landmark", "kind"): ("bus_stop", "parking_area", "food_stall", "gas_station", "cafe"),
    ("TrafficLightAhead", "state"): ("r", "y", "g"),
}
MESSAGES = (m.Observation, m.Plan, m.Status, m.EpisodeEvent, m.Progress)
PARTS = (s.Snapshot, s.EgoState, s.LaneLine, s.Obstacle, s.Landmark, s.TrafficLightAhead, s.CrossingAhead, CameraModel,
         m.GoalHint)


def field_comments(cls) -> dict[str, str]:
    """Each field's comment in the class source: the one on its line, after those just above it."""
    src = inspect.getsource(cls)
    above: list[str] = []
    out: dict[str, str] = {}
    lines: dict[int, list] = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        lines.setdefault(tok.start[0], []).append(tok)
    names = {f.name for f in dataclasses.fields(cls)}
    for _, toks in sorted(lines.items()):
        kinds = [t for t in toks if t.type not in (tokenize.INDENT, tokenize.DEDENT, tokenize.NL, tokenize.NEWLINE)]
        if kinds and kinds[0].type == tokenize.COMMENT:
            above.append(kinds[0].string.lstrip("# ").strip())
            continue
        if len(kinds) >= 2 and kinds[0].type == tokenize.NAME and kinds[1].string == ":" and kinds[0].string in names:
            own = [t.string.lstrip("# ").strip() for t in kinds if t.type == tokenize.COMMENT]
            text = " ".join(above + own).strip()
            if text:
                out[kinds[0].string] = text
        above = []
    return out


def _unit(name: str) -> str:
    if name in FIELD_UNITS:
        return FIELD_UNITS[name]
    return next((u for suffix, u in SUFFIX_UNITS if name.endswith(suffix)), "")


def _type(tp, meta: dict) -> dict:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        (inner,) = [a for a in typing.get_args(tp) if a is not type(None)]
        return {**_type(inner, meta), "nullable": True}
    if origin is list:
        (item,) = typing.get_args(tp)
        return {"type": "list", "max_items": codec.MAX_LIST_LEN, "items": _type(item, {})}
    if tp is np.ndarray:
        return {"type": "ndarray", "dtype": meta.get("dtype", "float64"), "shape": list(meta.get("shape", [None]))}
    if dataclasses.is_dataclass(tp):
        return {"type": "object", "ref": tp.__name__}
    return {"type": {bool: "bool", int: "int", float: "float", str: "str", bytes: "bytes"}[tp]}


def describe_class(cls) -> dict:
    hints = typing.get_type_hints(cls)
    notes = field_comments(cls)
    fields = []
    for f in dataclasses.fields(cls):
        entry = {"name": f.name, **_type(hints[f.name], dict(f.metadata))}
        unit = _unit(f.name)
        if unit and (entry["type"] in ("float", "int", "ndarray") or entry.get("items", {}).get("type") == "float"):
            entry["unit"] = unit
        if (cls.__name__, f.name) in VALUES:
            entry["values"] = list(VALUES[(cls.__name__, f.name)])
        if f.default is not dataclasses.MISSING and not isinstance(f.default, (bytes, np.ndarray)):
            entry["default"] = f.default
        if f.name in notes:
            entry["doc"] = notes[f.name]
        fields.append(entry)
    doc = inspect.getdoc(cls) or ""
    return {"doc": doc.split("\n\n")[0].replace("\n", " "), "fields": fields}


def schema() -> dict:
    """The whole wire format, as docs/protocol.schema.json holds it."""
    return {
        "protocol": "legodrive",
        "protocol_version": m.PROTOCOL_VERSION,
        "encoding": {
            "container": "msgpack (binary strings as bin, text as str)",
            "envelope": {"schema": "the string 'legodrive'", "protocol_version": "int, this schema's",
                         "type": "the message's name, a key of 'messages'", "body": "map of the message's fields"},
            "object": "a map with exactly the fields listed (none missing, none extra)",
            "ndarray": {"__nd__": "dtype name", "shape": "list of ints",
                        "data": "bin: the values, little-endian, C order; floats finite"},
            "float": "int or float, finite", "max_payload_bytes": codec.MAX_PAYLOAD_BYTES,
            "signed_plan": "agent/plan carries b'LDP1' | HMAC-SHA256(grant plan key, body) | body",
        },
        "keys": {name: {"key": f"{PREFIX}/{{run_id}}/{suffix}", "publisher": PUBLISHED_BY[name][0],
                        "message": PUBLISHED_BY[name][1]} for name, suffix in KEYS.items()},
        "messages": {cls.__name__: describe_class(cls) for cls in MESSAGES},
        "types": {cls.__name__: describe_class(cls) for cls in PARTS},
    }


class SchemaError(ValueError):
    """A payload the schema does not allow; the message says where."""


_SCALAR_OK = {"bool": lambda v: isinstance(v, bool), "str": lambda v: isinstance(v, str),
              "bytes": lambda v: isinstance(v, bytes), "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
              "float": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)}


def _check(value, spec: dict, sch: dict, where: str) -> None:
    if value is None:
        if not spec.get("nullable"):
            raise SchemaError(f"{where}: null is not allowed")
        return
    kind = spec["type"]
    if kind in _SCALAR_OK:
        if not _SCALAR_OK[kind](value):
            raise SchemaError(f"{where}: {type(value).__name__} is not a {kind}")
        if "values" in spec and value not in spec["values"]:
            raise SchemaError(f"{where}: {value!r} is not one of {spec['values']}")
    elif kind == "list":
        if not isinstance(value, list) or len(value) > spec["max_items"]:
            raise SchemaError(f"{where}: not a list of at most {spec['max_items']} items")
        for i, v in enumerate(value):
            _check(v, spec["items"], sch, f"{where}[{i}]")
    elif kind == "ndarray":
        _check_array(value, spec, where)
    elif kind == "object":
        _check_object(value, sch["types"][spec["ref"]], sch, where)
    else:
        raise SchemaError(f"{where}: the schema names an unknown type {kind!r}")


def _check_array(value, spec: dict, where: str) -> None:
    if not isinstance(value, dict) or set(value) != {"__nd__", "shape", "data"}:
        raise SchemaError(f"{where}: not an ndarray map")
    if value["__nd__"] != spec["dtype"]:
        raise SchemaError(f"{where}: dtype {value['__nd__']!r}, the schema says {spec['dtype']}")
    shape = value["shape"]
    want = spec["shape"]
    if len(shape) != len(want) or any(w is not None and w != n for w, n in zip(want, shape)):
        raise SchemaError(f"{where}: shape {shape}, the schema says {want}")
    itemsize = np.dtype(spec["dtype"]).itemsize
    if not isinstance(value["data"], bytes) or len(value["data"]) != itemsize * int(np.prod(shape)):
        raise SchemaError(f"{where}: {len(value['data'])} data bytes for shape {shape}")


def _check_object(value, spec: dict, sch: dict, where: str) -> None:
    if not isinstance(value, dict):
        raise SchemaError(f"{where}: not a map")
    names = [f["name"] for f in spec["fields"]]
    if set(value) != set(names):
        raise SchemaError(f"{where}: fields {sorted(value)}, the schema says {sorted(names)}")
    for f in spec["fields"]:
        _check(value[f["name"]], f, sch, f"{where}.{f['name']}")


def validate(payload: bytes, sch: dict | None = None, key: str | None = None) -> str:
    """The message type of `payload` if `sch` (by default this build's) allows it (and, given the
    key name, e.g. "plan", the message that key carries); else `SchemaError` says why."""
    sch = sch or schema()
    env = msgpack.unpackb(payload, raw=False)
    if not isinstance(env, dict) or set(env) != set(sch["encoding"]["envelope"]):
        raise SchemaError(f"envelope: keys {sorted(env) if isinstance(env, dict) else type(env).__name__}")
    if env["schema"] != sch["protocol"] or env["protocol_version"] != sch["protocol_version"]:
        raise SchemaError(f"envelope: {env['schema']!r} version {env['protocol_version']!r}")
    name = env["type"]
    if name not in sch["messages"]:
        raise SchemaError(f"envelope: unknown message type {name!r}")
    if key is not None and sch["keys"][key]["message"] != name:
        raise SchemaError(f"{key} carries {sch['keys'][key]['message']}, not {name}")
    _check_object(env["body"], sch["messages"][name], sch, name)
    return name


def markdown_tables(sch: dict | None = None) -> str:
    """Every message and part as a markdown table (docs/protocol.md carries them between markers)."""
    sch = sch or schema()
    out = []
    for group in ("messages", "types"):
        for name, spec in sch[group].items():
            out += [f"#### {name}", "", spec["doc"], "", "| field | type | unit | meaning |", "| --- | --- | --- | --- |"]
            for f in spec["fields"]:
                tp = f["type"]
                if tp == "ndarray":
                    tp = f"{f['dtype']}[{', '.join('N' if n is None else str(n) for n in f['shape'])}]"
                elif tp == "list":
                    tp = f"list of {f['items'].get('ref', f['items']['type'])}"
                elif tp == "object":
                    tp = f["ref"]
                tp += " or nil" if f.get("nullable") else ""
                doc = f.get("doc", "")
                if "values" in f:
                    doc += ("; " if doc else "") + "one of " + ", ".join(f"`{v!r}`" for v in f["values"])
                doc = doc.replace("|", "\\|")
                out.append(f"| `{f['name']}` | {tp} | {f.get('unit', '')} | {doc} |")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    import sys

    print(markdown_tables() if "--markdown" in sys.argv else json.dumps(schema(), indent=1), end="")
