"""Who may do what on a run's zenoh keys: per-run credentials, access rules, plan signatures, TLS.

The simulator's session is a zenoh router; the agent and any monitor join it as clients.
With security on (the default), three things hold:

1. Authentication (`transport/auth/usrpwd`): a client must present one of the run's fresh
   credentials (random, made per run) or its connection is refused. The agent's are handed to
   the agent process on its stdin, never on a command line or in an environment.
2. Access control (`access_control`, default deny): only the agent may put on `agent/plan`
   and `agent/status`; nobody but the simulator's own session publishes `sim/**` or
   `episode/**`; every authenticated client may subscribe to the run's keys. A monitor's
   credentials therefore read everything and write nothing.
3. Plan signatures: each plan is sent as `MAGIC | HMAC-SHA256(plan_key, body) | body` and the
   simulator checks the tag before it decodes anything, so even a message that got past the
   rules (a leaked monitor password, a misconfigured router in between) is counted in
   `rejected_messages` and never executed.

TLS (`tls/` endpoints with the user's certificate and key, optionally mutual) encrypts the
link between machines; a non-loopback listener without TLS is refused unless the user says
`insecure`. Every config is built here, as a plain dict, so it can be dumped (secrets redacted)
next to the run's results.
"""
from __future__ import annotations

import copy
import hashlib
import hmac
import ipaddress
import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

PLAN_MAGIC = b"LDP1"
TAG_BYTES = 32
REDACTED = "<redacted>"
_SECRET_KEYS = {"password", "plan_key", "dictionary_file"}


class AccessError(ValueError):
    """A configuration that would expose the run (or cannot be built): the CLI exits 2 with this."""


@dataclass(frozen=True)
class Credential:
    user: str
    password: str = field(repr=False)


@dataclass(frozen=True)
class Grant:
    """What one client is given to join a run: where, as whom, and (for the agent) the plan key."""

    run_id: str
    endpoint: str
    role: str  # "agent" or "monitor"
    user: str
    password: str = field(repr=False)
    plan_key_hex: str = field(default="", repr=False)  # the agent's only
    ca_certificate: str = ""  # the CA a TLS client checks the simulator against

    def to_json(self) -> str:
        return json.dumps(self.__dict__, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Grant":
        try:
            d = json.loads(text)
            g = cls(**{k: d[k] for k in ("run_id", "endpoint", "role", "user", "password")},
                    plan_key_hex=d.get("plan_key_hex", ""), ca_certificate=d.get("ca_certificate", ""))
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise AccessError(f"not a run grant (JSON with run_id, endpoint, role, user, password): {e}") from None
        if g.role not in ("agent", "monitor"):
            raise AccessError(f"grant role must be agent or monitor, not {g.role!r}")
        return g

    @property
    def plan_key(self) -> bytes:
        return bytes.fromhex(self.plan_key_hex) if self.plan_key_hex else b""

    def credential(self) -> Credential:
        return Credential(self.user, self.password)


@dataclass(frozen=True)
class RunSecrets:
    """Fresh per run: nobody who was not handed them can join, and old runs' secrets are worthless."""

    run_id: str
    sim: Credential
    agent: Credential
    monitor: Credential
    plan_key: bytes = field(repr=False)

    @classmethod
    def fresh(cls, run_id: str) -> "RunSecrets":
        def cred(role: str) -> Credential:
            return Credential(f"{role}-{secrets.token_hex(4)}", secrets.token_urlsafe(24))

        return cls(run_id, cred("sim"), cred("agent"), cred("monitor"), secrets.token_bytes(32))

    def grant(self, role: str, endpoint: str, ca_certificate: str = "") -> Grant:
        if role == "agent":
            return Grant(self.run_id, endpoint, role, self.agent.user, self.agent.password, self.plan_key.hex(),
                         ca_certificate)
        if role == "monitor":
            return Grant(self.run_id, endpoint, role, self.monitor.user, self.monitor.password, "", ca_certificate)
        raise AccessError(f"no grant for role {role!r}")

    def write_dictionary(self, folder: Path) -> Path:
        """The credentials file zenoh's usrpwd reads: user:password lines, readable by this user only."""
        return write_private(Path(folder) / "credentials.txt",
                             "".join(f"{c.user}:{c.password}\n" for c in (self.agent, self.monitor)))


def write_private(path: Path, text: str) -> Path:
    """Write `text` to a file created readable and writable by this user only (mode 0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for `tls/` endpoints. The simulator needs `certificate` and `key`; a client needs
    `ca` (the CA that signed the simulator's certificate) and, for mutual TLS, its own pair."""

    certificate: str = ""
    key: str = ""
    ca: str = ""
    mutual: bool = False

    def check(self, side: str) -> None:
        need = {"sim": ("certificate", "key") + (("ca",) if self.mutual else ()),
                "client": ("ca",) + (("certificate", "key") if self.mutual else ())}[side]
        for name in need:
            p = getattr(self, name)
            if not p:
                raise AccessError(f"TLS on the {side} side needs --tls-{'cert' if name == 'certificate' else name}")
            if not Path(p).is_file():
                raise AccessError(f"TLS {name} file {p} does not exist")


# -- endpoints --------------------------------------------------------------------------------
def endpoint_host(endpoint: str) -> tuple[str, str]:
    """(protocol, host) of a zenoh endpoint such as `tcp/127.0.0.1:7447` or `tls/[::1]:7447`."""
    if "/" not in endpoint:
        raise AccessError(f"endpoint {endpoint!r} must look like tcp/HOST:PORT or tls/HOST:PORT")
    proto, rest = endpoint.split("/", 1)
    rest = rest.split("#", 1)[0].split("?", 1)[0]
    host = rest[1:rest.index("]")] if rest.startswith("[") else rest.rsplit(":", 1)[0]
    if proto not in ("tcp", "tls"):
        raise AccessError(f"endpoint {endpoint!r}: protocol must be tcp or tls, not {proto!r}")
    return proto, host


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_listen(endpoint: str, insecure: bool = False) -> None:
    """A listener other machines can reach must be TLS, unless the user insists (`insecure`)."""
    proto, host = endpoint_host(endpoint)
    if proto != "tls" and not is_loopback(host) and not insecure:
        raise AccessError(f"refusing to listen on {endpoint} without TLS: anyone on the network could read the "
                          f"run; use tls/{endpoint.split('/', 1)[1]} with --tls-cert/--tls-key, or --insecure")


# -- the rules ----------------------------------------------------------------------------------
def acl(run_id: str, agent_user: str, monitor_user: str) -> dict:
    base = f"legodrive/{run_id}"
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {"id": "subscribe-run", "permission": "allow", "flows": ["ingress"], "messages": ["declare_subscriber"],
             "key_exprs": [f"{base}/**"]},
            {"id": "receive-run", "permission": "allow", "flows": ["egress"], "messages": ["put"],
             "key_exprs": [f"{base}/**"]},
            {"id": "agent-writes", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
             "key_exprs": [f"{base}/agent/plan", f"{base}/agent/status"]},
            {"id": "agent-sees-readers", "permission": "allow", "flows": ["egress"], "messages": ["declare_subscriber"],
             "key_exprs": [f"{base}/agent/**"]},
        ],
        "subjects": [{"id": "agent", "usernames": [agent_user]}, {"id": "monitor", "usernames": [monitor_user]}],
        "policies": [{"rules": ["subscribe-run", "receive-run"], "subjects": ["agent", "monitor"]},
                     {"rules": ["agent-writes", "agent-sees-readers"], "subjects": ["agent"]}],
    }


def _base(mode: str, listen: list[str], connect: list[str]) -> dict:
    # no scouting: endpoints are given; without `delay: 0` a router waits 0.5 s for scouting at open
    return {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
            "listen": {"endpoints": listen}, "connect": {"endpoints": connect}}


def _tls_block(tls: TlsFiles, side: str) -> dict:
    t: dict = {}
    if tls.ca:
        t["root_ca_certificate"] = str(tls.ca)
    if side == "sim":
        t.update(listen_certificate=str(tls.certificate), listen_private_key=str(tls.key))
    elif tls.certificate:
        t.update(connect_certificate=str(tls.certificate), connect_private_key=str(tls.key))
    if tls.mutual:
        t["enable_mtls"] = True
    return t


def sim_config(listen: str, run_secrets: RunSecrets | None, dictionary_file: Path | None,
               tls: TlsFiles | None = None) -> dict:
    """The simulator's zenoh config: a router on `listen`; with secrets, authenticated and ruled."""
    if run_secrets is None:  # the plain loop: peers, no authentication (benchmarks' baseline)
        return _base("peer", [listen], [])
    c = _base("router", [listen], [])
    c["transport"] = {"auth": {"usrpwd": {"user": run_secrets.sim.user, "password": run_secrets.sim.password,
                                          "dictionary_file": str(dictionary_file)}}}
    if tls is not None:
        tls.check("sim")
        c["transport"]["link"] = {"tls": _tls_block(tls, "sim")}
    c["access_control"] = acl(run_secrets.run_id, run_secrets.agent.user, run_secrets.monitor.user)
    return c


def client_config(connect: str, credential: Credential | None, tls: TlsFiles | None = None) -> dict:
    if credential is None:
        return _base("peer", [], [connect])
    c = _base("client", [], [connect])
    c["transport"] = {"auth": {"usrpwd": {"user": credential.user, "password": credential.password}}}
    if tls is not None:
        tls.check("client")
        c["transport"]["link"] = {"tls": _tls_block(tls, "client")}
    return c


def to_zenoh(config: dict):
    """A zenoh.Config with every top-level section of `config` inserted as JSON."""
    import zenoh

    z = zenoh.Config()
    for key, value in config.items():
        try:
            z.insert_json5(key, json.dumps(value))
        except Exception as e:  # zenoh's own message names the field
            raise AccessError(f"zenoh rejects the config's {key!r} section: {e}") from None
    return z


def redacted(config: dict) -> dict:
    """`config` with passwords and key material replaced, fit to write next to a run's results."""
    out = copy.deepcopy(config)

    def walk(d):
        if isinstance(d, dict):
            for k in list(d):
                if k in _SECRET_KEYS or k.endswith("private_key"):
                    d[k] = REDACTED
                else:
                    walk(d[k])
        elif isinstance(d, list):
            for x in d:
                walk(x)

    walk(out)
    return out


def dump(config: dict, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("// the zenoh config this run used; secrets redacted\n" + json.dumps(redacted(config), indent=2) + "\n")
    return path


# -- plan signatures ----------------------------------------------------------------------------
def sign(key: bytes, body: bytes) -> bytes:
    return PLAN_MAGIC + hmac.new(key, body, hashlib.sha256).digest() + body


def body_of(blob: bytes) -> bytes:
    """The plan inside a signed message, unchecked (for readers without the key: monitors)."""
    head = len(PLAN_MAGIC) + TAG_BYTES
    return blob[head:] if blob.startswith(PLAN_MAGIC) and len(blob) >= head else blob


def verify(key: bytes, blob: bytes) -> tuple[bytes | None, str]:
    """(body, "") if `blob` carries a valid tag for `key`, else (None, the reason)."""
    head = len(PLAN_MAGIC) + TAG_BYTES
    if len(blob) < head or not blob.startswith(PLAN_MAGIC):
        return None, "unsigned"
    body = blob[head:]
    if not hmac.compare_digest(blob[len(PLAN_MAGIC):head], hmac.new(key, body, hashlib.sha256).digest()):
        return None, "bad signature"
    return body, ""
