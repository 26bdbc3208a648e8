"""Only the run's own agent steers: real zenoh sessions on loopback, a real third process's attack."""
import datetime
import ipaddress
import json
import queue
import secrets
import time
from dataclasses import replace

import numpy as np
import pytest
import zenoh

from cosim import access as sim_access
from cosim.episode import EpisodeConfig
from cosim.result import TIMING_KEYS
from lego_protocol import access, codec
from lego_protocol.access import AccessError, Credential, TlsFiles
from lego_protocol.client import MonitorClient
from lego_protocol.keys import keys
from lego_protocol.messages import PROTOCOL_VERSION, Plan
from scenario_suite.runner import ZenohOptions, agent_command, run_single

IGNORED = TIMING_KEYS + ("rejected_messages", "rejected_reasons")


def comparable(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in IGNORED}


def swerve(obs) -> Plan:
    """The attack of the issue: 15 m to the left, at speed."""
    t = np.linspace(0.0, 6.0, 61)
    return Plan(obs.run_id, obs.step, t, 8.0 * t, 15.0 * np.clip(t / 3.0, 0, 1), np.full_like(t, 8.0), agent="attacker")


def _open(config: dict):
    return zenoh.open(access.to_zenoh(config))


@pytest.fixture(scope="module")
def keep_lane(town_assets):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="light", seed=0, run_id="t-access")
    return cfg, run_single(cfg, "oracle", "zenoh", assets=town_assets("grid"))


@pytest.mark.sim
def test_forged_plans_from_a_third_session_are_never_executed(keep_lane, town_assets, tmp_path):
    cfg, plain = keep_lane
    assert plain["success"] and plain["rejected_messages"] == 0
    box = {"sent": 0}

    def on_ready(sim):
        ep = sim.endpoint
        # no credentials, or a guessed password: the simulator refuses the connection
        with pytest.raises(zenoh.ZError, match="connect"):
            _open({**access.client_config(ep, None), "mode": "client"})
        with pytest.raises(zenoh.ZError, match="connect"):
            _open(access.client_config(ep, Credential(sim.secrets.agent.user, "password123")))
        # a leaked monitor grant joins, reads, and has every put dropped by the access rules
        box["mon"] = MonitorClient(sim.grant("monitor"))
        # a thief with the agent's login but not its plan key: its plans arrive and fail the tag check
        box["thief"] = _open(access.client_config(ep, sim.grant("agent").credential()))
        box["wrong_key"] = secrets.token_bytes(32)
        box["sim"] = sim

    def on_obs(obs):
        k = keys(obs.run_id)
        forged = codec.encode(swerve(obs))
        for payload in (forged, access.sign(box["wrong_key"], forged), b"\x00garbage\xff" * 7):
            box["mon"].publish(k["plan"], payload)
            box["thief"].put(k["plan"], payload)
            box["sent"] += 1
        # and a forged frame of this very step, its goal 15 m to the left, sent ahead of the real one:
        # only the simulator may publish observations, so the agent never answers it
        hint = replace(obs.goal_hint, y_m=obs.goal_hint.y_m + 15.0)
        for who in (box["mon"].session, box["thief"]):
            who.put(k["observation"], codec.encode(replace(obs, goal_hint=hint)))

    r = run_single(cfg, "oracle", "zenoh", tmp_path, assets=town_assets("grid"), on_observation=on_obs,
                   on_sim_ready=on_ready)
    box["mon"].close()
    box["thief"].close()
    assert r["success"] and not r["offroad"] and r["termination"] == plain["termination"]
    assert comparable(r) == comparable(plain)
    # every plan that reached the simulator was counted, with its reason; the monitor's never arrived
    assert r["rejected_messages"] == box["sent"] >= 3 * r["n_plans"] > 0
    assert r["rejected_reasons"] == {"plan bad signature": box["sent"] // 3, "plan unsigned": 2 * box["sent"] // 3}
    assert json.loads((tmp_path / "result.json").read_text())["rejected_messages"] == box["sent"]


@pytest.mark.sim
def test_a_plan_of_another_protocol_version_is_rejected_with_its_reason(keep_lane, town_assets):
    """An agent built for protocol 3, holding the run's real login and plan key: its plans pass the
    signature check, fail the version check, are counted with the reason, and never drive."""
    import msgpack

    cfg, plain = keep_lane
    box = {"sent": 0}

    def on_ready(sim):
        box["old"], box["key"] = _open(access.client_config(sim.endpoint, sim.grant("agent").credential())), \
            sim.secrets.plan_key

    def on_obs(obs):
        env = msgpack.unpackb(codec.encode(swerve(obs)), raw=False)
        old = {"schema": "legodrive", "version": 3, "type": "Plan", "body": env["body"]}
        box["old"].put(keys(obs.run_id)["plan"], access.sign(box["key"], msgpack.packb(old, use_bin_type=True)))
        box["sent"] += 1

    r = run_single(cfg, "oracle", "zenoh", assets=town_assets("grid"), on_observation=on_obs, on_sim_ready=on_ready)
    box["old"].close()
    assert comparable(r) == comparable(plain) and box["sent"] > 0
    # all of them, but perhaps the one answering the last frame, which can arrive after the session closed
    (reason, count), = r["rejected_reasons"].items()
    assert reason == f"protocol version 3, this build speaks {PROTOCOL_VERSION}" and box["sent"] - 1 <= count <= box["sent"]


@pytest.mark.sim
def test_a_monitor_sees_every_observation_and_status(town_assets):
    cfg = EpisodeConfig(town="village", command="Keep the lane", traffic="light", seed=2, run_id="t-monitor",
                        max_sim_s=20.0)
    box = {"sent": []}

    def on_ready(sim):
        box["mon"] = MonitorClient(sim.grant("monitor"))

    r = run_single(cfg, "oracle", "zenoh", assets=town_assets("village"), on_sim_ready=on_ready,
                   on_observation=lambda o: box["sent"].append(o.step))
    mon = box["mon"]
    seen: dict[str, list] = {}
    deadline = time.monotonic() + 3.0
    done_at = None
    while time.monotonic() < deadline and (done_at is None or time.monotonic() < done_at + 0.5):
        try:  # until the simulator's "done", and half a second more for what the agent sent last
            name, msg = mon.messages.get(timeout=0.1)
        except queue.Empty:
            continue
        seen.setdefault(name, []).append(msg)
        if name == "sim_status" and msg.state == "done" and done_at is None:
            done_at = time.monotonic()
    mon.close()
    assert r["termination"] != "error" and r["rejected_messages"] == 0
    assert [o.step for o in seen["observation"]] == box["sent"]
    assert [(s.sender, s.state) for s in seen["agent_status"]][:1] == [("agent", "ready")]
    assert seen["sim_status"][-1].state == "done"
    assert len(seen["plan"]) >= r["n_plans"] > 0  # every plan the simulator executed, and maybe one it did not


def _certificates(folder, common_name="127.0.0.1"):
    """A CA and a server certificate for 127.0.0.1 signed by it (PEM files in `folder`)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.timezone.utc)

    def name(cn):
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def pem_key(key, path):
        path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name(f"test CA {common_name}")).issuer_name(name(f"test CA {common_name}"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(name(common_name)).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1")),
                                                        x509.DNSName("localhost")]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    (folder / "cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    pem_key(key, folder / "key.pem")
    return TlsFiles(str(folder / "cert.pem"), str(folder / "key.pem"), str(folder / "ca.pem"))


@pytest.mark.sim
def test_tls_episode_equals_the_plain_one_and_a_client_without_the_ca_is_refused(keep_lane, town_assets, tmp_path):
    cfg, plain = keep_lane
    tls = _certificates(tmp_path / "pki")
    other = _certificates(tmp_path / "other")
    box = {}

    def on_ready(sim):
        assert sim.endpoint.startswith("tls/127.0.0.1:")
        box["endpoint"] = sim.endpoint
        # the right password over a CA that did not sign the simulator's certificate: refused
        cred = sim.grant("agent").credential()
        with pytest.raises(zenoh.ZError, match="connect"):
            _open(access.client_config(sim.endpoint, cred, TlsFiles(ca=other.ca)))
        # plain tcp to a tls listener: refused too
        with pytest.raises(zenoh.ZError, match="connect"):
            _open(access.client_config("tcp/" + sim.endpoint.split("/", 1)[1], cred))

    r = run_single(cfg, "oracle", "zenoh", tmp_path / "run", assets=town_assets("grid"), on_sim_ready=on_ready,
                   zenoh=ZenohOptions(tls=tls))
    assert box["endpoint"] and comparable(r) == comparable(plain) and r["rejected_messages"] == 0
    dumped = (tmp_path / "run" / "zenoh.json5").read_text()
    assert '"listen_certificate"' in dumped and access.REDACTED in dumped and "BEGIN" not in dumped


def test_listeners_off_loopback_need_tls_or_insecure():
    sim_access.check_listen("tcp/127.0.0.1:7447")
    sim_access.check_listen("tcp/[::1]:7447")
    sim_access.check_listen("tls/0.0.0.0:7447")
    with pytest.raises(AccessError, match="without TLS"):
        sim_access.check_listen("tcp/0.0.0.0:7447")
    with pytest.raises(AccessError, match="without TLS"):
        sim_access.check_listen("tcp/192.168.1.20:7447")
    sim_access.check_listen("tcp/0.0.0.0:7447", insecure=True)
    with pytest.raises(AccessError, match="protocol"):
        sim_access.check_listen("udp/127.0.0.1:7447")
    with pytest.raises(AccessError, match="--tls-cert"):
        TlsFiles(key="k.pem").check("sim")


def test_secrets_stay_off_the_command_line_and_out_of_the_dump(tmp_path):
    s = sim_access.RunSecrets.fresh("t-secret")
    grant = s.grant("agent", "tcp/127.0.0.1:7447")
    cmd = " ".join(agent_command("t-secret", grant.endpoint, "oracle", None, grant_on_stdin=True))
    assert "--grant-stdin" in cmd and grant.password not in cmd and grant.plan_key_hex not in cmd
    d = s.write_dictionary(tmp_path)
    assert d.stat().st_mode & 0o077 == 0
    cfg = sim_access.sim_config("tcp/127.0.0.1:7447", s, d)
    text = access.dump(cfg, tmp_path / "zenoh.json5").read_text()
    for secret in (s.sim.password, s.agent.password, s.monitor.password, str(d)):
        assert secret not in text
    assert s.agent.user in text and '"default_permission": "deny"' in text
    assert sim_access.RunSecrets.fresh("t-secret").agent.password != s.agent.password


def test_signatures():
    key = secrets.token_bytes(32)
    body = b"plan bytes"
    assert access.verify(key, access.sign(key, body)) == (body, "")
    assert access.verify(key, access.sign(secrets.token_bytes(32), body)) == (None, "bad signature")
    tampered = bytearray(access.sign(key, body))
    tampered[-1] ^= 1
    assert access.verify(key, bytes(tampered)) == (None, "bad signature")
    assert access.verify(key, body) == (None, "unsigned")
    with pytest.raises(AccessError, match="grant"):
        access.Grant.from_json('{"run_id": "x"}')
    g = replace(sim_access.RunSecrets.fresh("r").grant("monitor", "tcp/127.0.0.1:1"))
    assert access.Grant.from_json(g.to_json()) == g and g.plan_key == b""


def test_mutual_tls_needs_a_client_certificate(tmp_path):
    """With --mtls the simulator checks the client's certificate too: the agent with one is served,
    a client that has the password and the CA but no certificate is refused."""
    import threading

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    from lego_protocol.examples import example_observation, example_plan
    from cosim.transport import ZenohSimTransport
    from lego_protocol.client import AgentClient

    pki = _certificates(tmp_path / "pki")
    ca = x509.load_pem_x509_certificate((tmp_path / "pki" / "ca.pem").read_bytes())
    # the CA's key is not kept by _certificates: sign the client with a CA of its own, trusted by both
    ca_key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "client CA")])
    client_ca = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(ca_key.public_key())
                 .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
                 .not_valid_after(now + datetime.timedelta(days=1))
                 .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
                 .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "agent")]))
            .issuer_name(name).public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("agent")]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    both = tmp_path / "both-cas.pem"
    both.write_bytes(ca.public_bytes(serialization.Encoding.PEM) + client_ca.public_bytes(serialization.Encoding.PEM))
    (tmp_path / "agent.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (tmp_path / "agent.key").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                           serialization.NoEncryption()))
    sim = ZenohSimTransport("t-mtls", tls=TlsFiles(pki.certificate, pki.key, str(both), mutual=True))
    try:
        grant = sim.grant("agent")
        with pytest.raises(zenoh.ZError, match="connect"):  # password and CA, no certificate
            _open(access.client_config(sim.endpoint, grant.credential(), TlsFiles(ca=str(both))))
        agent = AgentClient("t-mtls", sim.endpoint, grant,
                                    TlsFiles(str(tmp_path / "agent.pem"), str(tmp_path / "agent.key"), str(both), True))
        th = threading.Thread(target=agent.serve, args=(lambda o: example_plan(o.run_id, o.step),),
                              kwargs={"idle_timeout_s": 5.0, "max_observations": 1})
        th.start()
        assert sim.wait_agent_ready(10.0)
        obs = example_observation("raw", 64, 48)
        obs.run_id = "t-mtls"
        plan = sim.request_plan(obs, 5.0)
        th.join(10.0)
        agent.close()
        assert plan is not None and plan.step == obs.step and sim.decoder.rejected_total == 0
    finally:
        sim.close()
