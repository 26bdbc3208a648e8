"""The grant a client joins a run with, its zenoh config, and the plan signature format.

A run's simulator hands each client a `Grant` (JSON: where, as whom, and for the agent the
key it signs plans with). A client's session is a zenoh client that logs in with the grant's
credentials (`transport/auth/usrpwd`), over TLS when the grant carries a CA. Every plan goes out
as `MAGIC | HMAC-SHA256(plan_key, body) | body`. The simulator's side of all this (fresh
secrets, access rules, the router's config) is `cosim.access`; see docs/security.md.
"""
from __future__ import annotations

import copy
import hashlib
import hmac
import ipaddress
import json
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


def base_config(mode: str, listen: list[str], connect: list[str]) -> dict:
    # no scouting: endpoints are given; without `delay: 0` a router waits 0.5 s for scouting at open
    return {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
            "listen": {"endpoints": listen}, "connect": {"endpoints": connect}}


def tls_block(tls: TlsFiles, side: str) -> dict:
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


def client_config(connect: str, credential: Credential | None, tls: TlsFiles | None = None) -> dict:
    if credential is None:
        return base_config("peer", [], [connect])
    c = base_config("client", [], [connect])
    c["transport"] = {"auth": {"usrpwd": {"user": credential.user, "password": credential.password}}}
    if tls is not None:
        tls.check("client")
        c["transport"]["link"] = {"tls": tls_block(tls, "client")}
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
