import dataclasses

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lego_protocol import codec
from lego_protocol.examples import example_observation, example_plan
from lego_protocol.messages import PROTOCOL_VERSION, Observation, Plan


def observation(encoding="raw") -> Observation:
    return example_observation(encoding)


def plan() -> Plan:
    return example_plan()


def eq(a, b):
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(eq(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, list):
        return len(a) == len(b) and all(eq(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.parametrize("msg", [observation(), observation("jpeg"), plan()])
def test_round_trip(msg):
    assert eq(codec.decode(codec.encode(msg)), msg)


def envelope(msg) -> dict:
    return msgpack.unpackb(codec.encode(msg), raw=False)


def repack(env) -> bytes:
    return msgpack.packb(env, use_bin_type=True)


def test_a_foreign_protocol_version_is_rejected_with_its_reason():
    env = envelope(plan())
    assert env["protocol_version"] == PROTOCOL_VERSION
    env["protocol_version"] = 99
    with pytest.raises(codec.DecodeError, match=f"protocol version 99, this build speaks {PROTOCOL_VERSION}"):
        codec.decode(repack(env))
    old = {"schema": "legodrive", "version": 3, "type": "Plan", "body": envelope(plan())["body"]}  # before 4
    dec = codec.Decoder()
    assert dec(repack(env), Plan) is None and dec(repack(old), Plan) is None
    assert dict(dec.rejected) == {f"protocol version 99, this build speaks {PROTOCOL_VERSION}": 1,
                                  f"protocol version 3, this build speaks {PROTOCOL_VERSION}": 1}


def test_missing_field_is_rejected():
    env = envelope(plan())
    del env["body"]["speed_mps"]
    with pytest.raises(codec.DecodeError, match="missing field.*speed_mps"):
        codec.decode(repack(env))


def test_unknown_field_is_rejected():
    env = envelope(plan())
    env["body"]["extra"] = 1
    with pytest.raises(codec.DecodeError, match="unknown field"):
        codec.decode(repack(env))


def test_wrong_dtype_and_shape_are_rejected():
    env = envelope(plan())
    env["body"]["x_m"]["__nd__"] = "int64"
    with pytest.raises(codec.DecodeError, match="dtype"):
        codec.decode(repack(env))
    env = envelope(observation())
    env["body"]["snapshot"]["ego_lane"]["centre"]["shape"] = [11, 3]
    with pytest.raises(codec.DecodeError, match="shape"):
        codec.decode(repack(env))


def test_truncated_array_data_is_rejected():
    env = envelope(plan())
    env["body"]["t_s"]["data"] = env["body"]["t_s"]["data"][:-8]
    with pytest.raises(codec.DecodeError, match="do not fit"):
        codec.decode(repack(env))


def test_inconsistent_plan_and_frame_are_rejected():
    p = plan()
    p.x_m = p.x_m[:-1]
    with pytest.raises(codec.DecodeError, match="share one length"):
        codec.decode(codec.encode(p))
    o = observation()
    o.image = o.image[:-1]
    with pytest.raises(codec.DecodeError, match="raw"):
        codec.decode(codec.encode(o))
    p = plan()
    p.turn = "backwards"
    with pytest.raises(codec.DecodeError, match="Plan.turn"):
        codec.decode(codec.encode(p))


def test_non_finite_numbers_are_rejected():
    p = plan()
    p.speed_mps[3] = np.nan
    with pytest.raises(codec.DecodeError, match="non-finite"):
        codec.decode(codec.encode(p))


def test_oversized_payload_is_rejected():
    with pytest.raises(codec.DecodeError, match="exceeds"):
        codec.decode(b"\x00" * (codec.MAX_PAYLOAD_BYTES + 1))


def test_expected_type_is_enforced():
    with pytest.raises(codec.DecodeError, match="expected a Plan"):
        codec.decode(codec.encode(observation()), Plan)


def test_decoder_counts_rejections():
    d = codec.Decoder()
    assert d(b"junk") is None and d(codec.encode(plan()), Plan) is not None
    assert d.rejected_total == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2048))
def test_random_bytes_never_escape_as_other_errors(data):
    try:
        codec.decode(data)
    except codec.DecodeError:
        pass


_GOOD = codec.encode(observation())


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(_GOOD) - 1), st.integers(0, 255)), min_size=1, max_size=6))
def test_mutated_messages_decode_whole_or_are_rejected(edits):
    data = bytearray(_GOOD)
    for i, b in edits:
        data[i] = b
    try:
        msg = codec.decode(bytes(data))
    except codec.DecodeError:
        return
    assert isinstance(msg, Observation)  # a mutation that still decodes yields a whole, valid message


def _json_like():
    # no subnormals: a library loaded before (compiled with flush-to-zero) may have switched them off
    leaf = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True, allow_subnormal=False),
                     st.text(max_size=5), st.binary(max_size=8))
    return st.recursive(leaf, lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=6), c,
                                                                                             max_size=4)), max_leaves=12)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["t_s", "x_m", "step", "run_id", "stops", "goal_x_m", "mask"]), _json_like())
def test_wrong_field_values_are_rejected_with_a_reason(field, value):
    env = envelope(plan())
    env["body"][field] = value
    try:
        codec.decode(repack(env))
    except codec.DecodeError as e:
        assert str(e)
