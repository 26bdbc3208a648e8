"""How observations reach the agent and plans come back: in-process or over zenoh.

Both sides speak the same codec; the simulator side is lockstep: it sends an Observation
and waits (with a timeout) for the Plan that answers that step, on the keys of
`lego_protocol.keys`. Over zenoh the simulator's session is a router that only the run's own
clients can join (`cosim.access`: fresh credentials, access rules, signed plans, optional TLS);
the agent's and monitors' side is `lego_protocol.client`.
"""
from __future__ import annotations

import queue
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Protocol

from cosim import access
from lego_protocol import codec
from lego_protocol.access import AccessError, Grant, TlsFiles, endpoint_host, to_zenoh, verify
from lego_protocol.client import Agent, payload, reads_frames
from lego_protocol.keys import TransportError, check_run_id, keys
from lego_protocol.messages import EpisodeEvent, Observation, Plan, Progress, Status

DEFAULT_AGENT_TIMEOUT_S = 5.0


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



class InProcTransport:
    """Calls the agent directly, but through the codec, so it behaves exactly like the wire."""

    def __init__(self, agent: Agent):
        self.agent = agent
        self.wants_frames = reads_frames(agent)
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


class ZenohSimTransport:
    """The simulator's side: listens on a loopback endpoint the agent process connects to."""

    def __init__(self, run_id: str, endpoint: str | None = None, secure: bool = True,
                 tls: TlsFiles | None = None, insecure: bool = False):
        """`secure=False` is the plain peer loop without authentication (benchmarks' baseline only);
        a non-loopback `endpoint` needs `tls` unless `insecure`."""
        import zenoh

        self.run_id = check_run_id(run_id)
        self.endpoint = endpoint or f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_tcp_port()}"
        access.check_listen(self.endpoint, insecure or tls is not None)
        if tls is None and endpoint_host(self.endpoint)[0] == "tls":
            raise AccessError(f"{self.endpoint} is a TLS endpoint: give the certificate and key (--tls-cert, --tls-key)")
        self.k = keys(run_id)
        self.decoder = codec.Decoder()
        self._plans: queue.Queue[bytes] = queue.Queue()
        self._ready = threading.Event()
        self.agent_status: Status | None = None  # the agent's "ready": what it declares
        self.tls = tls
        self._count_lock = threading.Lock()
        self.secrets = access.RunSecrets.fresh(run_id) if secure else None
        # the credentials file lives in a folder only this user can read, removed on close
        self._private = Path(tempfile.mkdtemp(prefix="legodrive-")) if secure else None
        dictionary = self.secrets.write_dictionary(self._private) if secure else None
        self.config = access.sim_config(self.endpoint, self.secrets, dictionary, tls)
        try:
            self.session = zenoh.open(to_zenoh(self.config))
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

    def grant(self, role: str) -> Grant | None:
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
        raw = payload(sample)
        if self.secrets is not None:  # the tag is checked before a byte of the plan is decoded
            raw, why = verify(self.secrets.plan_key, raw)
            if raw is None:
                with self._count_lock:
                    self.decoder.rejected[f"plan {why}"] += 1
                return
        self._plans.put(raw)

    def _remove_private(self) -> None:
        if self._private is not None:
            shutil.rmtree(self._private, ignore_errors=True)

    def _on_status(self, sample) -> None:
        st = self.decoder(payload(sample), Status)
        if st is not None and st.state == "ready" and not self._ready.is_set():
            self.agent_status = st
            self._ready.set()

    @property
    def wants_frames(self) -> bool:
        """Whether the agent reads camera frames, as its ready status said (until then: yes)."""
        return self.agent_status is None or self.agent_status.wants_frames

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


