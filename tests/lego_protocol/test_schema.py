"""The published schema is the one this build speaks, and every message on the wire fits it."""
import json
from pathlib import Path

import msgpack
import numpy as np
import pytest

from lego_protocol import codec
from lego_protocol.client import ready_status
from lego_protocol.examples import example_observation, example_plan
from lego_protocol.messages import PROTOCOL_VERSION, EpisodeEvent, Progress, Status
from lego_protocol.schema import SchemaError, schema, validate

PUBLISHED = Path(__file__).resolve().parents[2] / "docs" / "protocol.schema.json"


def published() -> dict:
    return json.loads(PUBLISHED.read_text())


def test_the_published_schema_is_this_builds():
    assert published() == json.loads(json.dumps(schema())), \
        "docs/protocol.schema.json is stale: python -m lego_protocol.schema > docs/protocol.schema.json"


def test_every_field_of_a_physical_quantity_has_a_unit():
    sch = published()
    for name, spec in {**sch["messages"], **sch["types"]}.items():
        for f in spec["fields"]:
            if f["type"] == "float" and f["name"] not in ("real_time_factor",):  # a ratio
                assert f.get("unit"), f"{name}.{f['name']} has no unit"
            if f["type"] == "ndarray":
                assert f.get("unit") and f["shape"], f"{name}.{f['name']}"


class Agent:
    track, reads_goal_hint, name = "sensors", False, "mine"


@pytest.mark.parametrize("msg, key", [
    (example_observation("raw"), "observation"), (example_observation("jpeg"), "observation"),
    (example_plan(), "plan"), (ready_status("run1", Agent()), "agent_status"),
    (Status("run1", "sim", "done", "the episode ended"), "sim_status"),
    (EpisodeEvent("run1", 3, 0.3, "collision", "v1"), "events"), (Progress("run1", "e1", 2.5, 3.0, 12.0), "progress")])
def test_every_message_kind_validates(msg, key):
    assert validate(codec.encode(msg), published(), key) == type(msg).__name__


def tamper(payload: bytes, change) -> bytes:
    env = msgpack.unpackb(payload, raw=False)
    change(env["body"])
    return msgpack.packb(env, use_bin_type=True)


@pytest.mark.parametrize("change, why", [
    (lambda b: b.update(turn="uphill"), "not one of"),
    (lambda b: b.update(extra=1), "fields"),
    (lambda b: b["x_m"].update(__nd__="float32"), "dtype"),
    (lambda b: b.update(step=1.5), "not a int"),
    (lambda b: b.update(goal_x_m=float("nan")), "not a float"),
])
def test_the_validator_rejects_what_the_schema_does_not_allow(change, why):
    with pytest.raises(SchemaError, match=why):
        validate(tamper(codec.encode(example_plan()), change), published())
    with pytest.raises(SchemaError, match="carries Observation"):
        validate(codec.encode(example_plan()), published(), "observation")


class Collect:
    """A recorder for run_single: every message of a real episode, as the wire carries it."""

    def __init__(self):
        self.payloads: list[tuple[str, bytes]] = []

    def observation(self, obs):
        self.payloads.append(("observation", codec.encode(obs)))

    def plan(self, plan):
        self.payloads.append(("plan", codec.encode(plan)))

    def event(self, ev):
        self.payloads.append(("events", codec.encode(ev)))


@pytest.mark.sim
def test_a_real_episodes_messages_validate():
    """Downtown in dense traffic: obstacles, landmarks, lights and lanes all on the wire."""
    from cosim.episode import EpisodeConfig
    from scenario_suite.runner import run_single

    rec = Collect()
    cfg = EpisodeConfig(town="downtown", command="Turn right at the next intersection", traffic="dense", seed=2,
                        max_sim_s=12.0, width_px=64, height_px=48)
    run_single(cfg, "oracle", "inproc", recorder=rec, pictures="none")
    kinds = [k for k, _ in rec.payloads]
    assert kinds.count("observation") > 5 and kinds.count("plan") > 5 and "events" in kinds
    sch = published()
    seen = {"obstacles": 0, "landmarks": 0, "traffic_lights": 0, "crossings": 0}
    for key, payload in rec.payloads:
        validate(payload, sch, key)
        if key == "observation":
            snap = codec.decode(payload).snapshot
            for k in seen:
                seen[k] += len(getattr(snap, k))
    assert all(seen.values()), seen
    assert np.isfinite(codec.decode(rec.payloads[0][1]).snapshot.ego.x_m)


def test_protocol_md_lists_the_fields_this_build_sends():
    from lego_protocol.schema import markdown_tables

    text = (PUBLISHED.parent / "protocol.md").read_text()
    section = text.split("<!-- fields: generated -->\n", 1)[1].split("<!-- fields: end -->", 1)[0]
    assert section == markdown_tables(published()), "docs/protocol.md's field tables are stale"
    assert f"version {PROTOCOL_VERSION})" in text.splitlines()[0]
