"""Episode recordings as MCAP with Foxglove's schemas (JSON encoding), and their summaries.

Channels, each stamped with the simulation time:

    /camera      foxglove.CompressedImage   the front camera (JPEG), as the agent got it
    /camera/labels foxglove.CompressedImage the frame's semantic labels in cosim.labels' colours (PNG),
                                            when the recording is made beside the simulator
    /tf          foxglove.FrameTransform    world -> ego (rear axle), so 3D panels place the rest
    /ego         foxglove.PoseInFrame       the ego's pose in the world frame
    /obstacles   foxglove.SceneUpdate       the nearest vehicles as cubes, in the ego frame
    /plan        foxglove.PosesInFrame      each planned trajectory, in the ego frame it was planned in
    /goal        foxglove.PoseInFrame       the goal the agent drove to, in the ego frame
    /events      legodrive.EpisodeEvent     collisions, red lights, steps done, termination

Open the file in Foxglove (File > Open local file, or drag it in): an Image panel on
/camera, a 3D panel with the frame `ego` shows /obstacles, /plan and /goal.
"""
from __future__ import annotations

import base64
import json
import math
import sys
import threading
from pathlib import Path

from lego_protocol.messages import EpisodeEvent, Observation, Plan

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
SCHEMAS = {
    "foxglove.CompressedImage": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}}},
    "foxglove.FrameTransform": {"type": "object", "properties": {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VEC3, "rotation": _QUAT}},
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}},
    "foxglove.PosesInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "poses": {"type": "array", "items": _POSE}}},
    "foxglove.SceneUpdate": {"type": "object", "properties": {
        "deletions": {"type": "array"},
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": _TIME, "frame_locked": {"type": "boolean"},
            "cubes": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "color": _COLOR}}}}}}}},
    "legodrive.EpisodeEvent": {"type": "object", "properties": {
        "timestamp": _TIME, "step": {"type": "integer"}, "kind": {"type": "string"}, "detail": {"type": "string"}}},
}
TOPICS = {"/camera": "foxglove.CompressedImage", "/camera/labels": "foxglove.CompressedImage", "/tf": "foxglove.FrameTransform", "/ego": "foxglove.PoseInFrame",
          "/obstacles": "foxglove.SceneUpdate", "/plan": "foxglove.PosesInFrame", "/goal": "foxglove.PoseInFrame",
          "/events": "legodrive.EpisodeEvent"}
CLASS_COLOUR = {"car": (0.2, 0.4, 0.9), "van": (0.9, 0.6, 0.2), "bus": (0.9, 0.8, 0.1), "bike": (0.8, 0.2, 0.6),
                "pedestrian": (0.1, 0.8, 0.3)}


def _stamp(t_s: float) -> dict:
    ns = int(round(max(t_s, 0.0) * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _quat(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def _pose(x: float, y: float, yaw: float = 0.0) -> dict:
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": _quat(float(yaw))}


class McapRecorder:
    """Writes what a run publishes (observations, plans, events) as it arrives. Zenoh delivers
    each key on its own thread, so a plan may come before its observation: it waits for it."""

    def __init__(self, path: str | Path):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._w = Writer(self._fh)
        self._w.start(profile="", library="lego-drive")
        self._channels = {}
        for topic, schema in TOPICS.items():
            sid = self._w.register_schema(schema, "jsonschema", json.dumps(SCHEMAS[schema]).encode())
            self._channels[topic] = self._w.register_channel(topic, "json", sid)
        self._obs_time: dict[int, float] = {}
        self._early_plans: dict[int, Plan] = {}
        self._lock = threading.Lock()
        self.counts = {t: 0 for t in TOPICS}
        self._closed = False

    def _put(self, topic: str, t_s: float, msg: dict) -> None:
        ns = int(round(max(t_s, 0.0) * 1e9))
        self._w.add_message(self._channels[topic], log_time=ns, data=json.dumps(msg).encode(), publish_time=ns)
        self.counts[topic] += 1

    def on_message(self, name: str, msg) -> None:
        """A MonitorClient's callback: record what matters."""
        with self._lock:
            if name == "observation":
                self._observation(msg)
                early = self._early_plans.pop(msg.step, None)
                if early is not None:
                    self._plan(early)
            elif name == "plan":
                if msg.step not in self._obs_time:
                    self._early_plans[msg.step] = msg
                else:
                    self._plan(msg)
            elif name == "event":
                self._event(msg)

    def observation(self, obs: Observation) -> None:
        self.on_message("observation", obs)

    def plan(self, plan: Plan) -> None:
        self.on_message("plan", plan)

    def labels(self, t_s: float, labels) -> None:
        """The label image (ids, `cosim.labels`) of the frame drawn at `t_s`, as a coloured PNG."""
        import cv2

        from cosim.labels import colourise

        ok, png = cv2.imencode(".png", colourise(labels)[:, :, ::-1])
        with self._lock:
            if ok and not self._closed:
                self._put("/camera/labels", t_s, {"timestamp": _stamp(t_s), "frame_id": "camera", "format": "png",
                                                  "data": base64.b64encode(png.tobytes()).decode()})

    def event(self, ev: EpisodeEvent) -> None:
        self.on_message("event", ev)

    def _observation(self, obs: Observation) -> None:
        if self._closed:
            return
        t, e, st = obs.sim_time_s, obs.snapshot.ego, _stamp(obs.sim_time_s)
        self._obs_time[obs.step] = t
        if obs.image_encoding == "jpeg" and obs.image:
            self._put("/camera", t, {"timestamp": st, "frame_id": "camera", "format": "jpeg",
                                     "data": base64.b64encode(obs.image).decode()})
        self._put("/tf", t, {"timestamp": st, "parent_frame_id": "world", "child_frame_id": "ego",
                             "translation": {"x": e.x_m, "y": e.y_m, "z": 0.0}, "rotation": _quat(e.yaw_rad)})
        self._put("/ego", t, {"timestamp": st, "frame_id": "world", "pose": _pose(e.x_m, e.y_m, e.yaw_rad)})
        cubes = [{"pose": _pose(o.x_m, o.y_m, o.heading_rad), "size": {"x": o.length_m, "y": o.width_m, "z": 1.6},
                  "color": dict(zip("rgba", (*CLASS_COLOUR.get(o.cls, (0.6, 0.6, 0.6)), 0.8)))}
                 for o in obs.snapshot.obstacles]
        self._put("/obstacles", t, {"deletions": [], "entities": [
            {"timestamp": st, "frame_id": "ego", "id": "obstacles", "lifetime": _stamp(0.6), "frame_locked": True,
             "cubes": cubes}]})

    def _plan(self, plan: Plan) -> None:
        if self._closed:
            return
        t = self._obs_time.pop(plan.step, None)
        if t is None:
            return  # a plan for an observation this recording never saw
        st = _stamp(t)
        xs, ys = plan.x_m, plan.y_m
        poses = [_pose(x, y, math.atan2(ys[min(i + 1, len(ys) - 1)] - ys[max(i - 1, 0)],
                                        xs[min(i + 1, len(xs) - 1)] - xs[max(i - 1, 0)]))
                 for i, (x, y) in enumerate(zip(xs, ys))]
        self._put("/plan", t, {"timestamp": st, "frame_id": "ego", "poses": poses})
        self._put("/goal", t, {"timestamp": st, "frame_id": "ego", "pose": _pose(plan.goal_x_m, plan.goal_y_m)})

    def _event(self, ev: EpisodeEvent) -> None:
        if self._closed:
            return
        self._put("/events", ev.sim_time_s, {"timestamp": _stamp(ev.sim_time_s), "step": ev.step, "kind": ev.kind,
                                             "detail": ev.detail})

    def close(self) -> dict:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._w.finish()
                self._fh.close()
        return dict(self.counts)


def record_live(grant_path: Path, out: str | Path, tls_ca: str | None = None, for_s: float = 0.0) -> dict:
    """Join a live run with its monitor grant and record it to `out` until it ends (or `for_s`
    seconds pass, or Ctrl-C); the message count per topic."""
    from lego_protocol.access import Grant, TlsFiles
    from lego_protocol.client import MonitorClient
    from scenario_suite.monitor import run_ended

    grant = Grant.from_json(Path(grant_path).read_text())
    rec = McapRecorder(out)
    ended = threading.Event()

    def on_message(name, msg):
        rec.on_message(name, msg)
        if run_ended(name, msg):
            ended.set()

    mon = MonitorClient(grant, TlsFiles(ca=tls_ca) if tls_ca else None, on_message=on_message)
    print(f"recording run {grant.run_id} to {out} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        ended.wait(for_s if for_s > 0 else None)
    except KeyboardInterrupt:
        pass
    finally:
        mon.close()
    return rec.close()


def summarise_mcap(path: str | Path) -> dict:
    """Channels with their schemas and message counts, and the time span (`lego-drive replay`)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            summary = reader.get_summary()
        except Exception as e:  # the mcap package raises struct and its own errors on foreign bytes
            raise ValueError(f"{path}: not an MCAP file ({type(e).__name__}: {e})") from None
        if summary is None or summary.statistics is None:
            raise ValueError(f"{path}: not a finished MCAP file (no summary section)")
        stats = summary.statistics
        channels = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            channels[ch.topic] = {"schema": schema.name if schema else "", "encoding": ch.message_encoding,
                                  "messages": stats.channel_message_counts.get(cid, 0)}
        kinds: dict[str, int] = {}
        fh.seek(0)
        for _, ch, msg in make_reader(fh).iter_messages(topics=["/events"]):
            k = json.loads(msg.data)["kind"]
            kinds[k] = kinds.get(k, 0) + 1
    return {"file": str(path), "messages": stats.message_count,
            "start_s": stats.message_start_time / 1e9, "end_s": stats.message_end_time / 1e9,
            "channels": dict(sorted(channels.items())), "events": kinds}
