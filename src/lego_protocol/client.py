"""The agent's and a monitor's side of a run over zenoh: join with a grant, answer or watch.

An agent is any callable `agent(observation) -> Plan`. `AgentClient(run_id, endpoint, grant)`
joins the simulator's router and `serve(agent)` answers each observation with a signed plan
until the simulator says done. It first reports "ready" with what the agent declares (its
`name`, `track`, `reads_goal_hint` and `wants_frames` attributes), which is all a remote
simulator learns about it.
"""
from __future__ import annotations

import queue
import threading
import time
from typing import Callable

from lego_protocol import access, codec
from lego_protocol.keys import TransportError, check_run_id, keys
from lego_protocol.messages import EpisodeEvent, Observation, Plan, Progress, Status

Agent = Callable[[Observation], Plan]


def join(connect: str, grant: access.Grant | None, tls: access.TlsFiles | None, what: str):
    """(config, session) of a client joining the simulator: with the grant's login, and TLS with the
    grant's CA unless `tls` says otherwise."""
    import zenoh

    if tls is None and grant is not None and grant.ca_certificate:
        tls = access.TlsFiles(ca=grant.ca_certificate)
    config = access.client_config(connect, grant.credential() if grant else None, tls)
    try:
        return config, zenoh.open(access.to_zenoh(config))
    except Exception as e:
        raise TransportError(f"cannot join {what}: {e}") from None


def payload(sample) -> bytes:
    return sample.payload.to_bytes()


def reads_frames(agent) -> bool:
    """Whether an agent reads camera frames (its `wants_frames`, default True): one that does not
    lets the simulator skip rendering and sends it observations without a frame."""
    return bool(getattr(agent, "wants_frames", True))


def declared(agent) -> tuple[str, bool]:
    """(track, reads_goal_hint) an agent (or its factory) declares by its attributes; undeclared,
    it reads the privileged track and no goal hint."""
    return str(getattr(agent, "track", "privileged")), bool(getattr(agent, "reads_goal_hint", False))


def ready_status(run_id: str, agent) -> Status:
    """The "ready" status that tells the simulator what `agent` declares."""
    track, hint = declared(agent)
    return Status(run_id, "agent", "ready", wants_frames=reads_frames(agent),
                  agent=str(getattr(agent, "name", "") or type(agent).__name__), track=track, reads_goal_hint=hint)


class AgentClient:
    """The agent's side: connects to the simulator, answers each Observation with a Plan."""

    def __init__(self, run_id: str, connect: str, grant: access.Grant | None = None,
                 tls: access.TlsFiles | None = None):
        """With a `grant` (the simulator's default) the agent authenticates and signs its plans."""
        self.run_id = check_run_id(run_id)
        self.k = keys(run_id)
        self.decoder = codec.Decoder()
        self._obs: queue.Queue[bytes] = queue.Queue()
        self._done = threading.Event()
        self.grant = grant
        self.config, self.session = join(connect, grant, tls, f"the simulator at {connect}")
        self._sub_obs = self.session.declare_subscriber(self.k["observation"], lambda s: self._obs.put(payload(s)))
        self._sub_status = self.session.declare_subscriber(self.k["sim_status"], self._on_status)
        self._pub_plan = self.session.declare_publisher(self.k["plan"], express=True)
        self._pub_status = self.session.declare_publisher(self.k["agent_status"], express=True)

    def _on_status(self, sample) -> None:
        st = self.decoder(payload(sample), Status)
        if st is not None and st.state == "done":
            self._done.set()
            self._obs.put(b"")  # wake the serving loop

    def serve(self, agent: Agent, idle_timeout_s: float = 60.0, max_observations: int | None = None) -> int:
        """Answer observations until the simulator says done, or nothing comes for `idle_timeout_s`."""
        answered = 0
        last = time.monotonic()
        while not self._done.is_set():
            if answered == 0:
                self._pub_status.put(codec.encode(ready_status(self.run_id, agent)))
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
            body = codec.encode(plan)
            self._pub_plan.put(access.sign(self.grant.plan_key, body) if self.grant else body)
            answered += 1
            if max_observations is not None and answered >= max_observations:
                break
        return answered

    def close(self) -> None:
        self.session.close()


class MonitorClient:
    """A read-only view of a run: every observation, plan, status and event, decoded.

    It joins with the run's monitor grant; the access rules let it subscribe and nothing else,
    so whatever it publishes never reaches the simulator.
    """

    def __init__(self, grant: access.Grant, tls: access.TlsFiles | None = None, on_message=None):
        self.grant = grant
        self.k = keys(grant.run_id)
        self.decoder = codec.Decoder()
        self.messages: queue.Queue[tuple[str, object]] = queue.Queue()
        self.on_message = on_message
        self.config, self.session = join(grant.endpoint, grant, tls, f"run {grant.run_id} at {grant.endpoint}")
        kinds = {self.k["observation"]: ("observation", Observation), self.k["plan"]: ("plan", Plan),
                 self.k["sim_status"]: ("sim_status", Status), self.k["agent_status"]: ("agent_status", Status),
                 self.k["events"]: ("event", EpisodeEvent), self.k["progress"]: ("progress", Progress)}
        self._subs = [self.session.declare_subscriber(key, self._handler(name, typ))
                      for key, (name, typ) in kinds.items()]

    def _handler(self, name: str, typ: type):
        def on_sample(sample) -> None:
            raw = payload(sample)
            if name == "plan":  # a monitor cannot check the tag, only read past it
                raw = access.body_of(raw)
            msg = self.decoder(raw, typ)
            if msg is None:
                return
            self.messages.put((name, msg))
            if self.on_message is not None:
                self.on_message(name, msg)
        return on_sample

    def publish(self, key: str, payload: bytes) -> None:
        """What a hostile monitor would try: the rules drop it before the simulator sees it."""
        self.session.put(key, payload)

    def close(self) -> None:
        self.session.close()
