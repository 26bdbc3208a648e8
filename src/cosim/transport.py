"""How observations reach the agent and plans come back: in-process or over zenoh.

Both sides speak the same codec; the simulator side is lockstep: it sends an Observation
and waits (with a timeout) for the Plan that answers that step. Key expressions:

    legodrive/<run>/sim/observation   legodrive/<run>/agent/plan
    legodrive/<run>/sim/status        legodrive/<run>/agent/status
    legodrive/<run>/episode/events    legodrive/<run>/sim/progress (<= 2 Hz, for monitors)

Over zenoh the simulator's session is a router that only the run's own clients can join
(`cosim.access`: fresh credentials, access rules, signed plans, optional TLS).
"""
from __future__ import annotations

import queue
import re
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Protocol

from cosim import access, codec
from cosim.messages import EpisodeEvent, Observation, Plan, Progress, Status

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
            "events": f"{base}/episode/events", "progress": f"{base}/sim/progress"}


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


def _join(connect: str, grant: access.Grant | None, tls: access.TlsFiles | None, what: str):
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


def _payload(sample) -> bytes:
    return sample.payload.to_bytes()


class ZenohSimTransport:
    """The simulator's side: listens on a loopback endpoint the agent process connects to."""

    def __init__(self, run_id: str, endpoint: str | None = None, secure: bool = True,
                 tls: access.TlsFiles | None = None, insecure: bool = False):
        """`secure=False` is the plain peer loop without authentication (benchmarks' baseline only);
        a non-loopback `endpoint` needs `tls` unless `insecure`."""
        import zenoh

        self.run_id = check_run_id(run_id)
        self.endpoint = endpoint or f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_tcp_port()}"
        access.check_listen(self.endpoint, insecure or tls is not None)
        if tls is None and access.endpoint_host(self.endpoint)[0] == "tls":
            raise access.AccessError(f"{self.endpoint} is a TLS endpoint: give the certificate and key (--tls-cert, --tls-key)")
        self.k = keys(run_id)
        self.decoder = codec.Decoder()
        self._plans: queue.Queue[bytes] = queue.Queue()
        self._ready = threading.Event()
        self.wants_frames = True
        self.tls = tls
        self._count_lock = threading.Lock()
        self.secrets = access.RunSecrets.fresh(run_id) if secure else None
        # the credentials file lives in a folder only this user can read, removed on close
        self._private = Path(tempfile.mkdtemp(prefix="legodrive-")) if secure else None
        dictionary = self.secrets.write_dictionary(self._private) if secure else None
        self.config = access.sim_config(self.endpoint, self.secrets, dictionary, tls)
        try:
            self.session = zenoh.open(access.to_zenoh(self.config))
        except Exception as e:
            self._remove_private()
            raise TransportError(f"cannot open the simulator's zenoh session on {self.endpoint}: {e}") from None
        self._pub_obs = self.session.declare_publisher(self.k["observation"], express=True)
        self._pub_status = self.session.declare_publisher(self.k["sim_status"], express=True)
        self._pub_events = self.session.declare_publisher(self.k["events"], express=True)
        self._pub_progress = self.session.declare_publisher(self.k["progress"], express=True)
        self._sub_plan = self.session.declare_subscriber(self.k["plan"], self._on_plan)
        self._sub_status = self.session.declare_subscriber(self.k["agent_status"], self._on_status)
        self.stale_plans = 0

    def grant(self, role: str) -> access.Grant | None:
        """What an agent or a monitor needs to join this run (None when security is off)."""
        if self.secrets is None:
            return None
        return self.secrets.grant(role, self.endpoint, self.tls.ca if self.tls else "")

    def write_grant(self, role: str, path: Path | None = None) -> Path | None:
        """The grant as a file only this user can read (in the run's private folder by default)."""
        g = self.grant(role)
        if g is None:
            return None
        path = Path(path) if path is not None else self._private / f"{role}.grant.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        return access.write_private(path, g.to_json())

    def _on_plan(self, sample) -> None:
        """Checked as it arrives, so every forged plan is counted even if no step waits for it."""
        raw = _payload(sample)
        if self.secrets is not None:  # the tag is checked before a byte of the plan is decoded
            raw, why = access.verify(self.secrets.plan_key, raw)
            if raw is None:
                with self._count_lock:
                    self.decoder.rejected[f"plan {why}"] += 1
                return
        self._plans.put(raw)

    def _remove_private(self) -> None:
        if self._private is not None:
            shutil.rmtree(self._private, ignore_errors=True)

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

    def publish_progress(self, progress: Progress) -> None:
        self._pub_progress.put(codec.encode(progress))

    def close(self, detail: str = "") -> None:
        try:
            self._pub_status.put(codec.encode(Status(self.run_id, "sim", "done", detail)))
        finally:
            self.session.close()
            self._remove_private()


class ZenohAgentTransport:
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
        self.config, self.session = _join(connect, grant, tls, f"the simulator at {connect}")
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
            body = codec.encode(plan)
            self._pub_plan.put(access.sign(self.grant.plan_key, body) if self.grant else body)
            answered += 1
            if max_observations is not None and answered >= max_observations:
                break
        return answered

    def close(self) -> None:
        self.session.close()


class ZenohMonitor:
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
        self.config, self.session = _join(grant.endpoint, grant, tls, f"run {grant.run_id} at {grant.endpoint}")
        kinds = {self.k["observation"]: ("observation", Observation), self.k["plan"]: ("plan", Plan),
                 self.k["sim_status"]: ("sim_status", Status), self.k["agent_status"]: ("agent_status", Status),
                 self.k["events"]: ("event", EpisodeEvent), self.k["progress"]: ("progress", Progress)}
        self._subs = [self.session.declare_subscriber(key, self._handler(name, typ))
                      for key, (name, typ) in kinds.items()]

    def _handler(self, name: str, typ: type):
        def on_sample(sample) -> None:
            raw = _payload(sample)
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
