"""Running a suite's episodes in batch: crash-safe, resumable, on a process pool or a Ray cluster.

Every result is appended to `results.jsonl` and fsynced as it finishes, so a run killed with
SIGKILL loses at most the episodes under way; `resume=True` runs only what is missing. The
run's `suite.json` records the suite's and the code's fingerprints, and a resume refuses to mix
results of a changed suite file or code version unless `force=True`.

An episode whose worker dies (a segfault, the OOM killer) or whose agent crashes is recorded
with termination "crash" and the reason, and the suite goes on: a pool that breaks is rebuilt,
and only an episode that was running in it when it broke is charged; charged twice, it is
recorded as crashed.
"""
from __future__ import annotations

import hashlib
import json
import os
import queue
import re
import secrets
import shutil
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Iterator

from cosim.episode import EpisodeConfig
from lego_protocol.messages import Progress
from scenario_suite.suite import Suite, SuiteError

EXECUTORS = ("pool", "ray")
CRASH_CHARGES = 2  # times an episode may be in flight when its pool breaks before it is recorded as crashed


@dataclass(frozen=True)
class Task:
    episode_id: str
    cfg: EpisodeConfig
    agent: str
    transport: str
    media_dir: str  # where a failed episode's pictures go ("" for none)
    split: str = "dev"  # the benchmark split the episode belongs to (scenario_suite.splits)
    agent_options: tuple = ()  # (key, value) pairs: keyword arguments of the agent's factory


# -- fingerprints ------------------------------------------------------------------------------
def suite_hash(suite: Suite) -> str:
    return hashlib.sha256(json.dumps(asdict(suite), sort_keys=True, default=str).encode()).hexdigest()[:16]


@lru_cache(maxsize=1)
def code_hash() -> str:
    """Of every file of the five packages (sources, town sources, shipped checkpoints)."""
    import cosim
    import lego_drive
    import lego_protocol
    import scenario_suite
    import sumo_scenarios

    h = hashlib.sha256()
    for pkg in (lego_protocol, sumo_scenarios, cosim, lego_drive, scenario_suite):
        root = Path(pkg.__file__).parent
        for f in sorted(root.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(f"{pkg.__name__}/{f.relative_to(root).as_posix()}\0".encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


# -- the results file ----------------------------------------------------------------------------
class ResultsLog:
    """`results.jsonl`: one result per line, appended and fsynced; a line cut short by a kill is
    dropped (and cut from the file, so the next append starts on a line of its own)."""

    def __init__(self, path: Path):
        self.path = path
        self.results: dict[str, dict] = {}
        if path.exists():
            good, bad = [], 0
            for line in path.read_bytes().split(b"\n"):
                if not line.strip():
                    continue
                try:
                    r = json.loads(line)
                    eid = r["episode_id"]
                except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
                    bad += 1
                    continue
                if eid not in self.results:
                    self.results[eid] = r
                    good.append(line)
                else:
                    bad += 1
            if bad:
                tmp = path.with_suffix(".jsonl.tmp")
                tmp.write_bytes(b"".join(g + b"\n" for g in good))
                os.replace(tmp, path)
        self._fh = None

    def append(self, result: dict) -> None:
        if self._fh is None:
            self._fh = open(self.path, "ab")
        self._fh.write(json.dumps(result, sort_keys=True).encode() + b"\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.results[result["episode_id"]] = result

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


# -- one episode, in a worker --------------------------------------------------------------------
_worker_progress = None  # this worker process's queue to the parent (set by the pool initializer)


def _init_worker(progress_queue) -> None:
    global _worker_progress
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per episode: torch reads this on import
    _worker_progress = progress_queue
    parent = os.getppid()

    def orphaned():  # the runner was killed (SIGKILL): stop, do not finish its episodes alone
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=orphaned, daemon=True).start()


@lru_cache(maxsize=8)
def _assets(town: str, net: str | None = None, additional: tuple[str, ...] = ()):
    """Town (or net) assets of this worker process: loaded once per town and worker, with the
    renderer's shared geometry, so an episode pays no start-up for them."""
    from cosim.episode import TownAssets

    return TownAssets.load(None if net else town, net, additional)


def run_task(task: Task, on_progress: Callable | None = None) -> dict:
    """One episode; whatever goes wrong is recorded in the result, never raised. `on_progress`
    gets its `Progress` at <= 2 Hz."""
    from scenario_suite.runner import run_single

    cfg = task.cfg
    media = Path(task.media_dir) if task.media_dir else None
    try:
        assets = _assets(cfg.town, cfg.net, tuple(cfg.additional))
        result = run_single(cfg, task.agent, task.transport, out_dir=media, assets=assets, on_progress=on_progress,
                            episode_id=task.episode_id, pictures="failed", agent_options=dict(task.agent_options))
    except Exception as e:  # an agent that would not start, a transport that broke: the suite goes on
        result = crashed(task, f"{type(e).__name__}: {e}")
        result["traceback"] = traceback.format_exc(limit=-4)
    if media is not None and media.exists():
        if result.get("success"):
            shutil.rmtree(media, ignore_errors=True)  # the world's scratch files; pictures are for failures
        else:
            result["media"] = f"episodes/{media.name}"
    result["episode_id"] = task.episode_id
    result["split"] = task.split
    return result


def _pool_task(task: Task) -> dict:
    """A pool worker's episode: it says it started and sends its progress down the pool's queue."""
    q = _worker_progress
    q.put(("started", task.episode_id))
    return run_task(task, lambda p: q.put(("progress", p)))


def crashed(task: Task, reason: str) -> dict:
    from scenario_suite.runner import refused_result

    r = refused_result(task.cfg, task.agent, task.transport, reason, termination="crash")
    r["episode_id"] = task.episode_id
    r["split"] = task.split
    return r


# -- executors -------------------------------------------------------------------------------------
def run_inline(tasks: list[Task], emit) -> Iterator[dict]:
    for t in tasks:
        yield run_task(t, emit)


def run_pool(tasks: list[Task], workers: int, emit) -> Iterator[dict]:
    """On a spawn process pool; rebuilt if a worker dies, charging only the episodes it ran."""
    ctx = get_context("spawn")
    pending = {t.episode_id: t for t in tasks}
    charges: dict[str, int] = {}
    while pending:
        q = ctx.Queue()
        started: set[str] = set()
        stop = threading.Event()

        def drain():
            while not stop.is_set() or not q.empty():
                try:
                    kind, body = q.get(timeout=0.1)
                except (queue.Empty, EOFError, OSError):
                    continue
                if kind == "started":
                    started.add(body)
                elif emit is not None:
                    emit(body)

        th = threading.Thread(target=drain, daemon=True)
        th.start()
        broken = False
        try:
            with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(q,)) as pool:
                futs = {pool.submit(_pool_task, t): t for t in pending.values()}
                for f in as_completed(futs):
                    t = futs[f]
                    try:
                        r = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except Exception as e:
                        r = crashed(t, f"{type(e).__name__}: {e}")
                    pending.pop(t.episode_id, None)
                    yield r
        finally:
            stop.set()
            th.join(timeout=5)
        if not broken:
            break
        for eid in sorted(started & set(pending)):  # the drain thread read the queue to the end
            charges[eid] = charges.get(eid, 0) + 1
            if charges[eid] >= CRASH_CHARGES:
                yield crashed(pending.pop(eid), "worker process died while running this episode")


def _ray_task(task: Task, progress_queue) -> dict:
    """A Ray worker's episode: progress goes to the driver through a Ray queue (an actor)."""
    emit = None
    if progress_queue is not None:
        def emit(progress):
            try:
                progress_queue.put_nowait(progress)
            except Exception:
                pass  # a full or gone queue never stops an episode
    return run_task(task, emit)


def run_ray(tasks: list[Task], workers: int, address: str | None, emit=None) -> Iterator[dict]:
    """On a Ray cluster: a local one of `workers` CPUs by default, or the one at `address`."""
    try:
        import ray
    except ImportError:
        raise SuiteError("--executor ray needs Ray: pip install 'ray==2.61.0'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    remote = ray.remote(num_cpus=1, max_retries=1)(_ray_task)
    q, stop, th = None, threading.Event(), None
    if emit is not None:
        from ray.util.queue import Empty, Queue

        q = Queue(maxsize=1000, actor_options={"num_cpus": 0})

        def drain():
            while not stop.is_set():
                try:
                    emit(q.get(timeout=0.2))
                except Empty:
                    continue
                except Exception:
                    return

        th = threading.Thread(target=drain, daemon=True)
        th.start()
    try:
        refs = {remote.remote(t, q): t for t in tasks}
        left = list(refs)
        while left:
            ready, left = ray.wait(left, num_returns=1)
            t = refs[ready[0]]
            try:
                yield ray.get(ready[0])
            except Exception as e:  # the worker died twice (Ray retried once)
                yield crashed(t, f"{type(e).__name__}: {str(e)[:500]}")
    finally:
        stop.set()
        if th is not None:
            th.join(timeout=2)
        if started_here:
            ray.shutdown()


# -- live monitoring -------------------------------------------------------------------------------
class SuiteHub:
    """The suite's zenoh router: monitors join it with `monitor.grant.json` from the run folder and
    see every episode's progress (<= 2 Hz) and each finished episode. Publishing with nobody
    listening costs a put per half second."""

    def __init__(self, name: str, out_dir: Path):
        from cosim.transport import ZenohSimTransport

        slug = re.sub(r"[^A-Za-z0-9_-]", "-", name)[:40]
        self.run_id = f"suite-{slug}-{secrets.token_hex(3)}"
        self.sim = ZenohSimTransport(self.run_id)
        self.grant_path = self.sim.write_grant("monitor", out_dir / "monitor.grant.json")

    def publish(self, progress) -> None:
        try:
            self.sim.publish_progress(progress)
        except Exception:
            pass  # a monitor's channel must never stop the suite

    def close(self) -> None:
        self.sim.close("suite done")


# -- the suite ---------------------------------------------------------------------------------------
def run_suite(suite: Suite, out_dir: Path, workers: int = 1, progress: bool = True, resume: bool = False,
              force: bool = False, executor: str = "pool", address: str | None = None, monitor: bool = True,
              media: bool = True) -> list[dict]:
    """Run every episode of `suite` not yet in `out_dir`/results.jsonl; the results in suite order.

    A folder that already holds results needs `resume=True`; results of another suite file or
    code version need `force=True` as well. `media`: pictures of each failed episode under
    `out_dir`/episodes/. `monitor`: serve live progress over zenoh (see SuiteHub).
    """
    if executor not in EXECUTORS:
        raise SuiteError(f"unknown executor {executor!r}; use one of {', '.join(EXECUTORS)}")
    out_dir = Path(out_dir)
    suite = suite.with_imports()
    out_dir.mkdir(parents=True, exist_ok=True)
    episodes = suite.episodes()
    log = ResultsLog(out_dir / "results.jsonl")
    meta_path = out_dir / "suite.json"
    meta = {"name": suite.name, "episodes": len(episodes), "suite_hash": suite_hash(suite), "code_hash": code_hash(),
            "agent": suite.agent, "agent_options": suite.agent_options, "split": suite.split, "track": suite.track,
            "thresholds": suite.thresholds,
            "tolerances": suite.tolerances}
    if log.results:
        if not resume:
            log.close()
            raise SuiteError(f"{out_dir} already holds {len(log.results)} results: pass --resume to finish that "
                             f"run, or choose another --out")
        old = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        changed = [k for k in ("suite_hash", "code_hash") if old.get(k) != meta[k]]
        if changed and not force:
            log.close()
            what = " and ".join({"suite_hash": "the suite file", "code_hash": "the code"}[k] for k in changed)
            raise SuiteError(f"{out_dir}: {what} changed since its results were made; resuming would mix them "
                             f"(--force to do it anyway, or choose another --out)")
        if changed:
            meta["mixed_with"] = old.get("mixed_with", []) + [{k: old.get(k) for k in ("suite_hash", "code_hash")}]
    meta_path.write_text(json.dumps(meta, indent=2, default=str))
    ids = {eid for eid, _ in episodes}
    todo_pairs = [(eid, cfg) for eid, cfg in episodes if eid not in log.results]
    media_root = out_dir / "episodes" if media else None
    tasks = [Task(eid, cfg, suite.agent, suite.transport,
                  str(media_root / f"{cfg.run_id}") if media_root else "", suite.split,
                  tuple(sorted(suite.agent_options.items()))) for eid, cfg in todo_pairs]
    hub = SuiteHub(suite.name, out_dir) if monitor else None
    emit = hub.publish if hub else None
    done = sum(eid in ids for eid in log.results)
    ok = sum(bool(r.get("success")) for eid, r in log.results.items() if eid in ids)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(episodes), initial=done, desc=suite.name, unit="episode", dynamic_ncols=True)
        if hub:
            bar.write(f"monitor live: lego-drive monitor --join {hub.grant_path}")
    try:
        if executor == "ray":
            stream = run_ray(tasks, workers, address, emit)
        elif workers <= 1:
            stream = run_inline(tasks, emit)
        else:
            stream = run_pool(tasks, workers, emit)
        for r in stream:
            log.append(r)
            done += 1
            ok += bool(r.get("success"))
            if hub:
                hub.publish(Progress(hub.run_id, r["episode_id"], float(r.get("sim_seconds") or 0.0),
                                     state="finished", termination=r["termination"], episodes_done=done,
                                     episodes_total=len(episodes), successes=ok))
            if bar:
                bar.set_postfix_str(f"success {ok / max(done, 1):.0%}", refresh=False)
                bar.update()
    finally:
        log.close()
        if bar:
            bar.close()
        if hub:
            hub.publish(Progress(hub.run_id, state="done", episodes_done=done, episodes_total=len(episodes),
                                 successes=ok))
            hub.close()
    return [log.results[eid] for eid, _ in episodes]
