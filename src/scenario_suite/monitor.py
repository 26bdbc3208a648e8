"""`lego-drive monitor`: a live, read-only terminal view of a run or a whole suite over zenoh.

It joins with the run's monitor grant (written to the run folder as `monitor.grant.json`,
mode 0600), subscribes to `legodrive/<run>/**`, and may join and leave at any time: the run
publishes the same whether anybody listens or not.
"""
from __future__ import annotations

import json
import queue
import sys
import time
from pathlib import Path

GRANT_NAME = "monitor.grant.json"


def find_grant(run: str | None, runs_dir: Path = Path("runs")) -> Path:
    """The monitor grant of run `run` (its run id or its folder's name) under `runs_dir`; without
    `run`, the newest one there."""
    from lego_protocol.access import Grant

    grants = sorted(runs_dir.glob(f"*/{GRANT_NAME}"), key=lambda p: p.stat().st_mtime, reverse=True)
    grants += sorted(runs_dir.glob(f"*/*/{GRANT_NAME}"), key=lambda p: p.stat().st_mtime, reverse=True)
    if run is None:
        if not grants:
            raise FileNotFoundError(f"no {GRANT_NAME} under {runs_dir}/: is a run or suite going? "
                                    f"(or give --join FILE)")
        return grants[0]
    for g in grants:
        if g.parent.name == run:
            return g
        try:
            if Grant.from_json(g.read_text()).run_id == run:
                return g
        except (ValueError, OSError):
            continue
    raise FileNotFoundError(f"no run {run!r} under {runs_dir}/ (looked for {GRANT_NAME} in its folders)")


def run_ended(name: str, msg) -> bool:
    """The message that says a run (or a suite) is over."""
    return (name == "sim_status" or name == "progress") and msg.state == "done"


def view_line(name: str, msg) -> dict:
    """One message as a flat dict: what the terminal view and `--json` print."""
    if name == "progress":
        d = {"msg": name, "state": msg.state, "episode": msg.episode_id}
        if msg.state == "running":
            d.update(t_s=msg.sim_time_s, speed_mps=msg.speed_mps, goal_m=msg.goal_distance_m, replans=msg.replans,
                     rtf=msg.real_time_factor)
        else:
            d.update(termination=msg.termination, done=msg.episodes_done, total=msg.episodes_total,
                     successes=msg.successes)
        return d
    if name == "observation":
        e = msg.snapshot.ego
        return {"msg": name, "step": msg.step, "t_s": round(msg.sim_time_s, 2), "speed_mps": round(e.speed_mps, 2),
                "x_m": round(e.x_m, 2), "y_m": round(e.y_m, 2)}
    if name == "plan":
        return {"msg": name, "step": msg.step, "agent": msg.agent, "compute_ms": round(msg.compute_ms, 2)}
    if name == "event":
        return {"msg": name, **{k: v for k, v in msg.__dict__.items() if isinstance(v, (str, int, float, bool))}}
    return {"msg": name, "sender": msg.sender, "state": msg.state, "detail": msg.detail}


def _human(d: dict) -> str | None:
    if d["msg"] == "progress" and d["state"] == "running":
        return (f"{d['episode'][:48]:<48} t={d['t_s']:6.1f}s v={d['speed_mps']:5.2f}m/s goal={d['goal_m']:7.2f}m "
                f"replans={d['replans']:4d} rtf={d['rtf']:5.1f}x")
    if d["msg"] == "progress":
        rate = d["successes"] / d["done"] if d["done"] else 0.0
        head = "run done" if d["state"] == "done" else f"finished {d['episode'][:48]} ({d['termination']})"
        return f"{head}  [{d['done']}/{d['total']} episodes, success {rate:.0%}]" if d["total"] else head
    if d["msg"] in ("observation", "plan"):
        return None  # the progress line says it at 2 Hz; a 10 Hz flood helps nobody
    return " ".join(f"{k}={v}" for k, v in d.items())


def watch(grant_path: Path, tls_ca: str | None = None, for_s: float = 0.0, as_json: bool = False,
          out=sys.stdout) -> int:
    from lego_protocol.access import Grant, TlsFiles
    from lego_protocol.client import MonitorClient

    grant = Grant.from_json(Path(grant_path).read_text())
    mon = MonitorClient(grant, TlsFiles(ca=tls_ca) if tls_ca else None)
    print(f"watching run {grant.run_id} at {grant.endpoint} (read-only)", file=sys.stderr, flush=True)
    tty = getattr(out, "isatty", lambda: False)() and not as_json
    t_end = time.monotonic() + for_s if for_s > 0 else None
    seen = 0
    try:
        while t_end is None or time.monotonic() < t_end:
            try:
                name, msg = mon.messages.get(timeout=0.5)
            except queue.Empty:
                continue
            seen += 1
            d = view_line(name, msg)
            if as_json:
                print(json.dumps(d), file=out, flush=True)
            else:
                text = _human(d)
                if text is not None:
                    live = d["msg"] == "progress" and d["state"] == "running"
                    print(("\r\033[K" + text) if tty else text, end="" if (tty and live) else "\n", file=out,
                          flush=True)
            if run_ended(name, msg):
                break
    except KeyboardInterrupt:
        pass
    finally:
        mon.close()
        if tty:
            print(file=out)
    return 0
