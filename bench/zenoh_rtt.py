"""Round trip of an Observation carrying a 640x480 frame: sim -> zenoh -> agent process -> Plan back.

The agent process is a real second process that decodes the Observation and answers with a
Plan at once. The reference, measured in the same run, is the in-process transport's round
trip (encode + decode both ways, no network): the difference is what zenoh costs. Both zenoh
set-ups are measured: `plain` (peers, no authentication) and `secure`, the default (router with
per-run credentials and access rules, signed plans): their difference is what security costs.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread, timed  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from lego_protocol.examples import example_observation, example_plan  # noqa: E402
from lego_protocol.messages import Observation, Plan  # noqa: E402


def echo_plan(obs: Observation) -> Plan:
    return example_plan(obs.run_id, obs.step)


def make_observation(encoding: str, step: int, run_id: str) -> Observation:
    rng = np.random.default_rng(step)
    img = cv2.GaussianBlur(rng.integers(0, 255, (480, 640, 3), dtype=np.uint8), (9, 9), 3)
    o = example_observation(encoding, 640, 480, img)
    o.step, o.run_id = step, run_id  # the simulator side drops plans for another run or step
    return o


def answered(plan: Plan | None) -> Plan:
    if plan is None:
        raise SystemExit("the echo agent did not answer within 5 s: the benchmark is void")
    return plan


def serve(run_id: str, endpoint: str, grant_on_stdin: bool) -> None:
    from lego_protocol.access import Grant
    from lego_protocol.client import AgentClient

    grant = Grant.from_json(sys.stdin.readline()) if grant_on_stdin else None
    t = AgentClient(run_id, endpoint, grant)
    t.serve(echo_plan, idle_timeout_s=20.0)
    t.close()


def main() -> None:
    single_thread()
    from cosim.transport import InProcTransport, ZenohSimTransport

    out = {}
    n = 400
    for enc, setup in (("jpeg", "plain"), ("jpeg", "secure"), ("raw", "plain"), ("raw", "secure")):
        run_id = f"rtt-{enc}-{setup}"
        secure = setup == "secure"
        sim = ZenohSimTransport(run_id, secure=secure)
        proc = subprocess.Popen([sys.executable, __file__, "--serve", run_id, sim.endpoint, str(int(secure))],
                                stdin=subprocess.PIPE)
        proc.stdin.write((sim.grant("agent").to_json() if secure else "").encode() + b"\n")
        proc.stdin.close()
        try:
            if not sim.wait_agent_ready(30):
                raise SystemExit("echo agent did not start")
            obs = [make_observation(enc, i, run_id) for i in range(n)]
            ip = InProcTransport(echo_plan)
            it = iter(obs)
            ref = timed(lambda: answered(ip.request_plan(next(it))), n)
            for o in obs[:20]:
                answered(sim.request_plan(o, 5.0))  # warm the link
            it = iter(obs)
            rtt = timed(lambda: answered(sim.request_plan(next(it), 5.0)), n)
        finally:
            sim.close()
            proc.wait(timeout=10)
        ms = lambda xs, q: float(np.percentile(np.asarray(xs) * 1e3, q))  # noqa: E731
        tag = enc if setup == "secure" else f"{enc}_plain"
        out[f"{enc}_payload_kb"] = round(len(obs[0].image) / 1024, 1)
        out[f"{tag}_zenoh_rtt_median_ms"] = round(ms(rtt, 50), 3)
        out[f"{tag}_zenoh_rtt_p99_ms"] = round(ms(rtt, 99), 3)
        out[f"{tag}_inproc_rtt_median_ms"] = round(ms(ref, 50), 3)
        out[f"{tag}_zenoh_overhead_median_ms"] = round(ms(rtt, 50) - ms(ref, 50), 3)
    for enc in ("jpeg", "raw"):
        out[f"{enc}_security_overhead_median_ms"] = round(out[f"{enc}_zenoh_rtt_median_ms"]
                                                         - out[f"{enc}_plain_zenoh_rtt_median_ms"], 3)
    out["target_overhead_ms"] = 3.0
    out["meets_target"] = out["jpeg_zenoh_overhead_median_ms"] <= 3.0
    emit("zenoh_rtt", samples=n, **out)


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--serve":
        serve(sys.argv[2], sys.argv[3], sys.argv[4] == "1")
    else:
        main()
