"""How observations reach the agent and plans come back: in-process or over zenoh.

Both sides speak the same codec; the simulator side is lockstep: it sends an Observation
and waits (with a timeout) for the Plan that answers that step. Key expressions:

    legodrive/<run>/sim/observation   legodrive/<run>/agent/plan
    legodrive/<run>/sim/status        legodrive/<run>/agent/status
    legodrive/<run>/episode/events
"""
from __future__ import annotations

import queue
import re
import socket
import threading
import time
from typing import Callable, Protocol

from cosim import codec
from cosim.messages import EpisodeEvent, Observation, Plan, Status

DEFAULT_AGENT_TIMEOUT_S = 5.0
_RUN_ID = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


class TransportError(RuntimeError):
    pass


def check_run_id(run_id: str) -> str:
    if not _RUN_ID.match(run_id):
        raise TransportError(f"run id {run_id!r} must be 1-64 letters, digits, '-' or '_'")
    return run_id


def keys(run_id: str) -> dict[str, str]:
    base = f"legodrive/{check_run_id(run_id)}"
    return {"observation": f"{base}/sim/observation", "plan": f"{base}/agent/plan",
            "sim_status": f"{base}/sim/status", "agent_status": f"{base}/agent/status",
            "events": f"{base}/episode/events"}


class SimTransport(Protocol):
    """The simulator's side. `send_observation` returns at once; `receive_plan` waits (at most
    `timeout_s`) for the plan answering a given step, so the simulator may keep stepping while
    the agent thinks. `request_plan` is the two in a row."""

    decoder: codec.Decoder
    wants_frames: bool  # whether the agent reads camera frames

    def send_observation(self, obs: Observation) -> None: ...
    def receive_plan(self, step: int, timeout_s: float) -> Plan | None: ...
    def request_plan(self, obs: Observation, timeout_s: float) -> Plan | None: ...
    def publish_event(self, event: EpisodeEvent) -> None: ...
    def close(self) -> None: ...


Agent = Callable[[Observation], Plan]


class InProcTransport:
    """Calls the agent directly, but through the codec, so it behaves exactly like the wire."""

    def __init__(self, agent: Agent):
        self.agent = agent
        self.wants_frames = bool(getattr(agent, "wants_frames", True))
        self.decoder = codec.Decoder()
        self.events: list[EpisodeEvent] = []
        self._pending: dict[int, bytes] = {}

    def send_observation(self, obs: Observation) -> None:
        seen = codec.decode(codec.encode(obs), Observation)
        t0 = time.perf_counter()
        plan = self.agent(seen)
        plan.compute_ms = (time.perf_counter() - t0) * 1e3
        self._pending[obs.step] = codec.encode(plan)

    def receive_plan(self, step: int, timeout_s: float = DEFAULT_AGENT_TIMEOUT_S) -> Plan | None:
        raw = self._pending.pop(step, None)
        return None if raw is None else self.decoder(raw, Plan)

    def request_plan(self, obs: Observation, timeout_s: float = DEFAULT_AGENT_TIMEOUT_S) -> Plan | None:
        self.send_observation(obs)
        return self.receive_plan(obs.step, timeout_s)

    def publish_event(self, event: EpisodeEvent) -> None:
        self.events.append(event)

    def close(self) -> None:
        pass


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def zenoh_config(listen: list[str] | None = None, connect: list[str] | None = None):
    """Peer mode, multicast scouting off, loopback endpoints only unless told otherwise."""
    import json

    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps(listen or []))
    c.insert_json5("connect/endpoints", json.dumps(connect or []))
    return c


def _payload(sample) -> bytes:
    return sample.payload.to_bytes()


class ZenohSimTransport:
    """The simulator's side: listens on a loopback endpoint the agent process connects to."""

    def __init__(self, run_id: str, endpoint: str | None = None):
        import zenoh

        self.run_id = run_id
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_tcp_port()}"
        self.k = keys(run_id)
        self.decoder = codec.Decoder()
        self._plans: queue.Queue[bytes] = queue.Queue()
        self._ready = threading.Event()
        self.wants_frames = True
        self.session = zenoh.open(zenoh_config(listen=[self.endpoint]))
        self._pub_obs = self.session.declare_publisher(self.k["observation"], express=True)
        self._pub_status = self.session.declare_publisher(self.k["sim_status"], express=True)
        self._pub_events = self.session.declare_publisher(self.k["events"], express=True)
        self._sub_plan = self.session.declare_subscriber(self.k["plan"], lambda s: self._plans.put(_payload(s)))
        self._sub_status = self.session.declare_subscriber(self.k["agent_status"], self._on_status)
        self.stale_plans = 0

    def _on_status(self, sample) -> None:
        st = self.decoder(_payload(sample), Status)
        if st is not None and st.state == "ready" and not self._ready.is_set():
            self.wants_frames = st.wants_frames
            self._ready.set()

    def wait_agent_ready(self, timeout_s: float) -> bool:
        return self._ready.wait(timeout_s)

    def send_observation(self, obs: Observation) -> None:
        self._pub_obs.put(codec.encode(obs))

    def request_plan(self, obs: Observation, timeout_s: float = DEFAULT_AGENT_TIMEOUT_S) -> Plan | None:
        self.send_observation(obs)
        return self.receive_plan(obs.step, timeout_s)

    def receive_plan(self, step: int, timeout_s: float = DEFAULT_AGENT_TIMEOUT_S) -> Plan | None:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                raw = self._plans.get(timeout=left)
            except queue.Empty:
                return None
            plan = self.decoder(raw, Plan)
            if plan is None:
                continue
            if plan.step == step and plan.run_id == self.run_id:
                return plan
            self.stale_plans += 1

    def publish_event(self, event: EpisodeEvent) -> None:
        self._pub_events.put(codec.encode(event))

    def close(self, detail: str = "") -> None:
        try:
            self._pub_status.put(codec.encode(Status(self.run_id, "sim", "done", detail)))
        finally:
            self.session.close()


class ZenohAgentTransport:
    """The agent's side: connects to the simulator, answers each Observation with a Plan."""

    def __init__(self, run_id: str, connect: str):
        import zenoh

        self.run_id = run_id
        self.k = keys(run_id)
        self.decoder = codec.Decoder()
        self._obs: queue.Queue[bytes] = queue.Queue()
        self._done = threading.Event()
        self.session = zenoh.open(zenoh_config(connect=[connect]))
        self._sub_obs = self.session.declare_subscriber(self.k["observation"], lambda s: self._obs.put(_payload(s)))
        self._sub_status = self.session.declare_subscriber(self.k["sim_status"], self._on_status)
        self._pub_plan = self.session.declare_publisher(self.k["plan"], express=True)
        self._pub_status = self.session.declare_publisher(self.k["agent_status"], express=True)

    def _on_status(self, sample) -> None:
        st = self.decoder(_payload(sample), Status)
        if st is not None and st.state == "done":
            self._done.set()
            self._obs.put(b"")  # wake the serving loop

    def serve(self, agent: Agent, idle_timeout_s: float = 60.0, max_observations: int | None = None) -> int:
        """Answer observations until the simulator says done, or nothing comes for `idle_timeout_s`."""
        answered = 0
        last = time.monotonic()
        while not self._done.is_set():
            if answered == 0:
                wants = bool(getattr(agent, "wants_frames", True))
                self._pub_status.put(codec.encode(Status(self.run_id, "agent", "ready", wants_frames=wants)))
            try:
                raw = self._obs.get(timeout=0.2 if answered == 0 else 1.0)
            except queue.Empty:
                if time.monotonic() - last > idle_timeout_s:
                    break
                continue
            if not raw:
                continue
            obs = self.decoder(raw, Observation)
            if obs is None:
                continue
            last = time.monotonic()
            t0 = time.perf_counter()
            plan = agent(obs)
            plan.compute_ms = (time.perf_counter() - t0) * 1e3
            self._pub_plan.put(codec.encode(plan))
            answered += 1
            if max_observations is not None and answered >= max_observations:
                break
        return answered

    def close(self) -> None:
        self.session.close()
