"""One versioned binary codec for every message: msgpack, numpy arrays as raw little-endian bytes.

Decoding validates everything against the dataclass definitions: the schema version, the
message type, every field's presence and type, array dtypes and shapes, and the payload
size. A malformed message raises `DecodeError` with a reason and is never half-used.
"""
from __future__ import annotations

import dataclasses
import types
import typing
from collections import Counter
from functools import lru_cache

import msgpack
import numpy as np

from lego_protocol import messages as m
from lego_protocol.camera import CameraModel

MAX_PAYLOAD_BYTES = 32 * 1024 * 1024
MAX_LIST_LEN = 4096
MESSAGE_TYPES = {cls.__name__: cls for cls in (m.Observation, m.Plan, m.EpisodeEvent, m.Status, m.Progress)}
ENVELOPE_KEYS = {"schema", "protocol_version", "type", "body"}
ALLOWED_DTYPES = {"float64", "float32", "int64", "int32", "uint8", "bool"}


class DecodeError(ValueError):
    pass


@lru_cache(maxsize=None)
def _field_names(cls) -> tuple[str, ...] | None:
    """A dataclass's field names (None for any other type): looked up once per type, not per value."""
    return tuple(f.name for f in dataclasses.fields(cls)) if dataclasses.is_dataclass(cls) else None


def _encode_value(v):
    names = _field_names(type(v))
    if names is not None:
        return {name: _encode_value(getattr(v, name)) for name in names}
    if isinstance(v, np.ndarray):
        a = np.ascontiguousarray(v)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        return {"__nd__": str(a.dtype), "shape": list(a.shape), "data": a.tobytes()}
    if isinstance(v, (list, tuple)):
        return [_encode_value(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def encode(msg) -> bytes:
    name = type(msg).__name__
    if name not in MESSAGE_TYPES:
        raise TypeError(f"not a message type: {name}")
    return msgpack.packb({"schema": "legodrive", "protocol_version": m.PROTOCOL_VERSION, "type": name,
                          "body": _encode_value(msg)}, use_bin_type=True)


@lru_cache(maxsize=None)
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _decode_array(raw, meta: dict, where: str) -> np.ndarray:
    if not isinstance(raw, dict) or set(raw) != {"__nd__", "shape", "data"}:
        raise DecodeError(f"{where}: expected an encoded array")
    dt, shape, data = raw["__nd__"], raw["shape"], raw["data"]
    if dt not in ALLOWED_DTYPES:
        raise DecodeError(f"{where}: dtype {dt!r} not allowed")
    if meta.get("dtype") and dt != meta["dtype"]:
        raise DecodeError(f"{where}: dtype {dt} but {meta['dtype']} expected")
    if not isinstance(shape, list) or not all(isinstance(n, int) and n >= 0 for n in shape):
        raise DecodeError(f"{where}: bad shape {shape!r}")
    want = meta.get("shape")
    if want is not None and (len(want) != len(shape) or any(w is not None and w != n for w, n in zip(want, shape))):
        raise DecodeError(f"{where}: shape {tuple(shape)} does not match {want}")
    if not isinstance(data, bytes):
        raise DecodeError(f"{where}: array data must be bytes")
    dtype = np.dtype(dt)
    if len(data) != int(np.prod(shape, dtype=np.int64)) * dtype.itemsize:
        raise DecodeError(f"{where}: {len(data)} data bytes do not fit shape {tuple(shape)} of {dt}")
    a = np.frombuffer(data, dtype=dtype.newbyteorder("<")).reshape(shape).astype(dtype, copy=True)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise DecodeError(f"{where}: non-finite values")
    return a


@lru_cache(maxsize=None)
def _shape_of(tp) -> tuple:
    """What kind of field type `tp` is, worked out once per type: ("union", optional, inner or None),
    ("list", item), ("dataclass",) or ("plain",)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        inner = [a for a in args if a is not type(None)]
        return "union", type(None) in args, inner[0] if len(inner) == 1 else None
    if origin is list:
        return ("list",) + typing.get_args(tp)
    return ("dataclass",) if dataclasses.is_dataclass(tp) else ("plain",)


def _decode_value(raw, tp, meta: dict, where: str):
    shape = _shape_of(tp)
    if shape[0] == "union":
        if raw is None and shape[1]:
            return None
        if shape[2] is None:
            raise DecodeError(f"{where}: unsupported union")
        return _decode_value(raw, shape[2], meta, where)
    if shape[0] == "list":
        (item,) = shape[1:]
        if not isinstance(raw, list):
            raise DecodeError(f"{where}: expected a list")
        if len(raw) > MAX_LIST_LEN:
            raise DecodeError(f"{where}: list of {len(raw)} items is too long")
        return [_decode_value(x, item, {}, f"{where}[{i}]") for i, x in enumerate(raw)]
    if tp is np.ndarray:
        return _decode_array(raw, meta, where)
    if shape[0] == "dataclass":
        return _decode_dataclass(raw, tp, where)
    if tp is bool:
        if not isinstance(raw, bool):
            raise DecodeError(f"{where}: expected bool")
        return raw
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise DecodeError(f"{where}: expected int")
        return raw
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise DecodeError(f"{where}: expected a number")
        if raw != raw or raw in (float("inf"), float("-inf")):
            raise DecodeError(f"{where}: non-finite number")
        return float(raw)
    if tp is str:
        if not isinstance(raw, str):
            raise DecodeError(f"{where}: expected str")
        return raw
    if tp is bytes:
        if not isinstance(raw, bytes):
            raise DecodeError(f"{where}: expected bytes")
        return raw
    raise DecodeError(f"{where}: unsupported field type {tp!r}")


@lru_cache(maxsize=None)
def _decode_fields(cls) -> tuple[frozenset, tuple]:
    """(field names, (name, type hint, metadata) of each field) of a dataclass, once per class."""
    hints = _hints(cls)
    fields = dataclasses.fields(cls)
    return frozenset(f.name for f in fields), tuple((f.name, hints[f.name], dict(f.metadata)) for f in fields)


def _decode_dataclass(raw, cls, where: str):
    if not isinstance(raw, dict):
        raise DecodeError(f"{where}: expected a {cls.__name__} map")
    names, fields = _decode_fields(cls)
    if raw.keys() != names:
        unknown = set(raw) - names
        if unknown:
            raise DecodeError(f"{where}: unknown field(s) {sorted(map(str, unknown))}")
        raise DecodeError(f"{where}: missing field(s) {sorted(names - set(raw))}")
    kwargs = {name: _decode_value(raw[name], hint, meta, f"{where}.{name}") for name, hint, meta in fields}
    return cls(**kwargs)


def _validate(msg) -> None:
    if isinstance(msg, m.Observation):
        if msg.image_encoding not in m.IMAGE_ENCODINGS:
            raise DecodeError(f"Observation.image_encoding {msg.image_encoding!r} is not one of {m.IMAGE_ENCODINGS}")
        cam: CameraModel = msg.camera
        if msg.image_encoding == "raw" and len(msg.image) != cam.width_px * cam.height_px * 3:
            raise DecodeError(f"Observation.image: {len(msg.image)} bytes for a raw "
                              f"{cam.width_px}x{cam.height_px} frame")
        if msg.image_encoding == "jpeg" and not msg.image.startswith(b"\xff\xd8"):
            raise DecodeError("Observation.image is not a JPEG")
        if msg.image_encoding == "none" and msg.image:
            raise DecodeError("Observation.image must be empty when image_encoding is 'none'")
    if isinstance(msg, m.Plan):
        n = len(msg.t_s)
        if not (len(msg.x_m) == len(msg.y_m) == len(msg.speed_mps) == n) or n < 2:
            raise DecodeError(f"Plan arrays must share one length >= 2 (t_s has {n})")
        if np.any(np.diff(msg.t_s) <= 0):
            raise DecodeError("Plan.t_s must be strictly increasing")
        if msg.turn not in m.TURNS:
            raise DecodeError(f"Plan.turn {msg.turn!r} is not one of {m.TURNS}")


def decode(payload: bytes, expect: type | None = None):
    """Decode one message; `expect` restricts the accepted type."""
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise DecodeError("payload is not bytes")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise DecodeError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        env = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True, max_bin_len=MAX_PAYLOAD_BYTES)
    except Exception as e:
        raise DecodeError(f"not msgpack: {type(e).__name__}: {e}") from None
    if isinstance(env, dict) and env.get("schema") == "legodrive" and "version" in env:  # before version 4
        raise DecodeError(f"protocol version {env['version']!r}, this build speaks {m.PROTOCOL_VERSION}")
    if not isinstance(env, dict) or set(env) != ENVELOPE_KEYS:
        raise DecodeError("not a legodrive envelope")
    if env["schema"] != "legodrive":
        raise DecodeError(f"unknown schema {env['schema']!r}")
    if env["protocol_version"] != m.PROTOCOL_VERSION:
        raise DecodeError(f"protocol version {env['protocol_version']!r}, this build speaks {m.PROTOCOL_VERSION}")
    cls = MESSAGE_TYPES.get(env["type"]) if isinstance(env["type"], str) else None
    if cls is None:
        raise DecodeError(f"unknown message type {env['type']!r}")
    if expect is not None and cls is not expect:
        raise DecodeError(f"got a {cls.__name__}, expected a {expect.__name__}")
    try:
        msg = _decode_dataclass(env["body"], cls, cls.__name__)
    except DecodeError:
        raise
    except (TypeError, ValueError) as e:
        raise DecodeError(f"{cls.__name__}: {e}") from None
    _validate(msg)
    return msg


class Decoder:
    """Decodes and counts rejections by reason, for transports that must not crash on bad input."""

    def __init__(self):
        self.rejected: Counter[str] = Counter()

    def __call__(self, payload: bytes, expect: type | None = None):
        try:
            return decode(payload, expect)
        except DecodeError as e:
            self.rejected[str(e).split(":")[0]] += 1
            return None

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())
