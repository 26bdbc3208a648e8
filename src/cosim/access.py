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

import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

from lego_protocol.access import AccessError, Credential, Grant, TlsFiles, base_config, endpoint_host, is_loopback, tls_block
from lego_protocol.keys import run_base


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


def check_listen(endpoint: str, insecure: bool = False) -> None:
    """A listener other machines can reach must be TLS, unless the user insists (`insecure`)."""
    proto, host = endpoint_host(endpoint)
    if proto != "tls" and not is_loopback(host) and not insecure:
        raise AccessError(f"refusing to listen on {endpoint} without TLS: anyone on the network could read the "
                          f"run; use tls/{endpoint.split('/', 1)[1]} with --tls-cert/--tls-key, or --insecure")


# -- the rules ----------------------------------------------------------------------------------
def acl(run_id: str, agent_user: str, monitor_user: str) -> dict:
    base = run_base(run_id)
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


def sim_config(listen: str, run_secrets: RunSecrets | None, dictionary_file: Path | None,
               tls: TlsFiles | None = None) -> dict:
    """The simulator's zenoh config: a router on `listen`; with secrets, authenticated and ruled."""
    if run_secrets is None:  # the plain loop: peers, no authentication (benchmarks' baseline)
        return base_config("peer", [listen], [])
    c = base_config("router", [listen], [])
    c["transport"] = {"auth": {"usrpwd": {"user": run_secrets.sim.user, "password": run_secrets.sim.password,
                                          "dictionary_file": str(dictionary_file)}}}
    if tls is not None:
        tls.check("sim")
        c["transport"]["link"] = {"tls": tls_block(tls, "sim")}
    c["access_control"] = acl(run_secrets.run_id, run_secrets.agent.user, run_secrets.monitor.user)
    return c


