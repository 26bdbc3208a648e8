"""`lego-drive dataset make`: drives in parallel worker processes, written atomically, resumable.

Drive i of a split has its own seed (SeedSequence of the dataset seed, the split and i) and
cycles over the towns (i mod 6), the densities (i div 6 mod 4) and the looks (i mod 5), so
every combination appears within 120 drives. Train and val never share a drive. A split
takes the frames of drives 0, 1, 2, ... in order until it has its size, whatever order
the workers finish in, so the content is the same for any number of workers and after any
interruption: a finished drive is a folder renamed into place in one step; a drive cut off
by a kill leaves only a temporary folder, removed and driven again on the next run.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from cosim.looks import LOOK_NAMES
from lego_drive.data.records import INDEX_FILE, MANIFEST_FILE, PAPER_TYPES, REQUEST_FILE, SCHEMA_VERSION, SPLITS
from scenario_suite.dataset.drive import DriveSpec, LabelRules, record_drive
from scenario_suite.names import check_names
from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM

DENSITIES = tuple(DENSITIES_VEH_PER_LANE_KM)
SPLIT_CODE = {"train": 0, "val": 1}


class DatasetError(ValueError):
    """Bad request or an output folder that holds something else: exit status 2."""


@dataclass(frozen=True)
class DatasetRequest:
    train: int = 4500
    val: int = 1000
    seed: int = 0
    width_px: int = 640
    height_px: int = 480
    towns: tuple[str, ...] = ("grid", "arterial", "highway", "suburb", "village", "downtown")
    traffic: tuple[str, ...] = DENSITIES
    looks: tuple[str, ...] = tuple(LOOK_NAMES)
    net: str = ""  # a user's net instead of the towns (towns then holds its one name)
    additional: tuple[str, ...] = ()

    def size(self, split: str) -> int:
        return self.train if split == "train" else self.val

    def validate(self) -> None:
        from cosim.looks import LOOK_NAMES

        for split in SPLITS:
            if not isinstance(self.size(split), int) or self.size(split) <= 0:
                raise DatasetError(f"--{split} must be a positive number of frames, not {self.size(split)}")
        if self.width_px < 64 or self.height_px < 48:
            raise DatasetError(f"frames of {self.width_px}x{self.height_px} are too small (at least 64x48)")
        if self.net:
            for f in (self.net, *self.additional):
                if not Path(f).is_file():
                    raise DatasetError(f"net or additional file not found: {f}")
            from scenario_suite.splits import is_test_net

            if is_test_net(self.net):
                raise DatasetError(f"{self.net} is held out for the test split (scenario_suite.splits): no dataset "
                                   f"draws it")
        else:
            from scenario_suite.splits import UNSEEN_DEV_GEN_MIN, is_test_town, is_unseen_dev_town
            from sumo_scenarios.towns import check_town_names

            check_town_names(self.towns, DatasetError)
            held = [t for t in self.towns if is_test_town(t)]
            if held:
                raise DatasetError(f"town {held[0]!r} is held out for the test split (scenario_suite.splits): no "
                                   f"dataset draws it")
            held = [t for t in self.towns if is_unseen_dev_town(t)]
            if held:
                raise DatasetError(f"town {held[0]!r} is a dev town no dataset draws (gen:{UNSEEN_DEV_GEN_MIN} on, "
                                   f"scenario_suite.splits): train on generated towns below it")
        check_names(self.traffic, DENSITIES, "traffic density", DatasetError)
        check_names(self.looks, LOOK_NAMES, "look", DatasetError)
        if not (self.towns and self.traffic and self.looks):
            raise DatasetError("towns, traffic and looks must each name at least one")

    def as_json(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def drive_spec(req: DatasetRequest, split: str, i: int) -> DriveSpec:
    seed = int(np.random.SeedSequence([req.seed, SPLIT_CODE[split], i]).generate_state(1)[0] % (2**31 - 1))
    return DriveSpec(split, i, req.towns[i % len(req.towns)],
                     req.traffic[(i // len(req.towns)) % len(req.traffic)], req.looks[i % len(req.looks)], seed,
                     req.width_px, req.height_px, req.net, tuple(req.additional))


@lru_cache(maxsize=32)  # drives cycle over the towns: a recipe's 26 towns stay loaded
def _assets(town: str, net: str = "", additional: tuple[str, ...] = ()):
    from cosim.episode import TownAssets

    return TownAssets.load(None if net else town, net or None, additional)


def _worker_init() -> None:
    import cv2

    cv2.setNumThreads(1)  # one libsumo and one OpenCV thread per worker: the workers share the cores


def drive_dir(root: Path, spec: DriveSpec) -> Path:
    return root / spec.split / "drives" / spec.name


def run_drive(root: Path, spec: DriveSpec, rules: LabelRules) -> dict:
    """Record one drive into its folder (atomically); return its summary. A finished drive is read back."""
    final = drive_dir(root, spec)
    if (final / "drive.json").is_file():
        return json.loads((final / "drive.json").read_text())
    rec = record_drive(spec, _assets(spec.town, spec.net, spec.additional), rules)
    tmp = final.parent / f".tmp-{spec.name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    lines = []
    for r, jpg, masks in rec.frames:
        (tmp / Path(r["image"]).name).write_bytes(jpg)
        for c, png in zip(r["commands"], masks):
            (tmp / Path(c["mask"]).name).write_bytes(png)
        lines.append(json.dumps(r, sort_keys=True))
    (tmp / "frames.jsonl").write_text("".join(line + "\n" for line in lines))
    summary = {"drive": spec.index, "split": spec.split, "town": spec.town, "traffic": spec.traffic,
               "look": spec.look, "seed": spec.seed, "command": rec.command, "termination": rec.termination,
               "kept": rec.kept, "frames": len(rec.frames), "stats": rec.stats}
    (tmp / "drive.json").write_text(json.dumps(summary, sort_keys=True))
    if final.exists():  # a finished copy from a run that was killed between rename and return
        shutil.rmtree(tmp)
        return json.loads((final / "drive.json").read_text())
    os.replace(tmp, final)
    return summary


# what a drive runs: the world, the towns, the protocol's geometry the oracle steers by, the oracle
# itself (not the learned agent beside it: re-tuning its thresholds draws the same data)
_GENERATOR_SOURCES = ("cosim", "sumo_scenarios", "lego_protocol", "lego_drive/data/grammar.py",
                      "lego_drive/data/records.py", "lego_drive/data/projection.py", "lego_drive/agents/oracle.py",
                      "lego_drive/frenet.py", "scenario_suite/dataset")


def generator_hash() -> str:
    """SHA-256 of the code that draws the data: a resumed run must not mix drives of two versions."""
    src = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for part in _GENERATOR_SOURCES:
        p = src / part
        files = [p] if p.is_file() else sorted(f for f in p.rglob("*") if f.is_file() and f.suffix in (".py", ".xml",
                                                                                                        ".toml"))
        for f in files:
            h.update(str(f.relative_to(src)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _check_folder(root: Path, req: DatasetRequest, generator: str, force: bool) -> None:
    reqf = root / REQUEST_FILE
    want = {**req.as_json(), "generator": generator}
    if root.exists() and any(root.iterdir()):
        if reqf.is_file():
            old = json.loads(reqf.read_text())
            if old != want:
                changed = [k for k in want if old.get(k) != want[k]]
                diff = ", ".join(f"{k} {old.get(k)} -> {want[k]}" for k in changed)
                if not force:
                    what = "was made by other code" if changed == ["generator"] else "holds a different dataset"
                    raise DatasetError(f"{root} {what} ({diff}); pass --force to replace it")
                shutil.rmtree(root)
        elif not force:
            raise DatasetError(f"{root} is not empty and holds no dataset; pass --force to replace it")
        else:
            shutil.rmtree(root)
    root.mkdir(parents=True, exist_ok=True)
    (root / REQUEST_FILE).write_text(json.dumps(want, indent=2, sort_keys=True))


def _schedule(root: Path, req: DatasetRequest, rules: LabelRules, workers: int, bar) -> dict[str, list[dict]]:
    """Run drives until every split's prefix of finished drives holds its size; summaries per split."""
    done: dict[str, dict[int, dict]] = {s: {} for s in SPLITS}
    shown = 0

    def prefix(split: str) -> tuple[int, int]:
        """(frames in the contiguous run of finished drives from 0, number of those drives)"""
        n = k = 0
        while k in done[split] and n < req.size(split):
            n += done[split][k]["frames"]
            k += 1
        return n, k

    def progress() -> None:
        nonlocal shown
        total = sum(min(prefix(s)[0], req.size(s)) for s in SPLITS)
        if bar is not None and total > shown:
            bar.update(total - shown)
        shown = total

    nxt = {s: 0 for s in SPLITS}

    def wanted(split: str, inflight: dict) -> bool:
        have = sum(d["frames"] for d in done[split].values())
        mean = have / len(done[split]) if done[split] else 8.0
        pending = sum(1 for (s, _) in inflight if s == split)
        return have + mean * pending < req.size(split) or prefix(split)[0] < req.size(split) and not pending

    # drives already on disk (a resumed run) count without a worker
    for split in SPLITS:
        base = root / split / "drives"
        if base.is_dir():
            for tmp in base.glob(".tmp-*"):
                shutil.rmtree(tmp, ignore_errors=True)
            for d in sorted(base.glob("d*")):
                if (d / "drive.json").is_file():
                    s = json.loads((d / "drive.json").read_text())
                    done[split][s["drive"]] = s
    progress()
    if workers <= 1:
        for split in SPLITS:
            i = 0
            while prefix(split)[0] < req.size(split):
                if i not in done[split]:
                    done[split][i] = run_drive(root, drive_spec(req, split, i), rules)
                    progress()
                i += 1
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_worker_init) as pool:
            inflight: dict = {}
            while True:
                for split in SPLITS:
                    while len(inflight) < 2 * workers and wanted(split, inflight):
                        while nxt[split] in done[split]:
                            nxt[split] += 1
                        i = nxt[split]
                        nxt[split] += 1
                        inflight[(split, i)] = pool.submit(run_drive, root, drive_spec(req, split, i), rules)
                if not inflight:
                    break
                finished, _ = wait(list(inflight.values()), return_when=FIRST_COMPLETED)
                for key in [k for k, f in inflight.items() if f in finished]:
                    s = inflight.pop(key).result()
                    done[key[0]][key[1]] = s
                progress()
                if all(prefix(s)[0] >= req.size(s) for s in SPLITS):
                    for f in inflight.values():
                        f.cancel()
                    break
    return {s: [done[s][k] for k in range(prefix(s)[1])] for s in SPLITS}


# the installed packages whose arithmetic reaches a frame's bytes (pyproject.toml pins lower bounds only)
LIBRARIES = ("numpy", "opencv-python-headless", "eclipse-sumo", "libsumo")


def library_versions() -> dict:
    """{package: version} of `LIBRARIES`, Python and the processor: a dataset drawn twice from one commit
    hashes the same only where these are the same too, so the manifest says which ones drew it."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_model()}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    import cv2  # the renderer's: it picks its kernels by the CPU's instruction sets (AVX2, AVX-512)

    out["opencv-cpu-features"] = cv2.getCPUFeaturesLine()  # '?' marks a set the processor lacks
    return out


def _cpu_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo), or the platform's word for it."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def code_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("lego-drive-sumo")
    except PackageNotFoundError:
        v = "unknown"
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=Path(__file__).parent,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        if rev:
            v += f"+g{rev}" + (".dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return v


def content_hash(root: Path) -> str:
    """SHA-256 over both splits' index files and every frame and mask they reference, in order."""
    h = hashlib.sha256()
    for split in SPLITS:
        idx = root / split / INDEX_FILE
        h.update(idx.read_bytes())
        for line in idx.read_text().splitlines():
            rec = json.loads(line)
            h.update((root / split / rec["image"]).read_bytes())
            for c in rec["commands"]:
                h.update((root / split / c["mask"]).read_bytes())
    return h.hexdigest()


def _count(values) -> dict:
    out: dict = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items()))


def split_counts(records: list[dict]) -> dict:
    cmds = [c for r in records for c in r["commands"]]
    by_type = _count(c["type"] for c in cmds)
    return {"frames": len(records), "commands": len(cmds), "drives": len({r["drive"] for r in records}),
            "by_town": _count(r["town"] for r in records), "by_traffic": _count(r["traffic"] for r in records),
            "by_look": _count(r["look"] for r in records), "by_type": by_type,
            "type_share": {t: round(by_type.get(t, 0) / max(len(cmds), 1), 4) for t in PAPER_TYPES},
            "by_kind": _count(c["steps"][0]["kind"] for c in cmds),
            "by_steps": _count(str(len(c["steps"])) for c in cmds),
            "val_only_wording": sum(bool(c["val_only_wording"]) for c in cmds),
            "forms": len({f for c in cmds for f in c["forms"]}),
            "texts": len({c["text"] for c in cmds})}


def _drop_shares(summaries: list[dict]) -> dict:
    tot: dict = {}
    for s in summaries:
        for k, v in s["stats"].items():
            tot[k] = tot.get(k, 0) + v
    g = max(tot.get("grounded", 0), 1)
    tot["share_of_grounded_dropped"] = {k: round(tot.get(k, 0) / g, 4) for k in (
        "behind_or_too_close", "too_far", "unreachable", "off_drivable", "mask_too_small", "occluded",
        "pixel_outside_mask")}
    tot["drives_discarded"] = sum(not s["kept"] for s in summaries)
    tot["drive_terminations"] = _count(s["termination"] for s in summaries)
    return tot


def _assemble(root: Path, req: DatasetRequest, summaries: dict[str, list[dict]]) -> dict[str, list[dict]]:
    out = {}
    for split in SPLITS:
        recs: list[dict] = []
        for s in summaries[split]:
            path = root / split / "drives" / f"d{s['drive']:05d}" / "frames.jsonl"
            for line in path.read_text().splitlines():
                if len(recs) < req.size(split):
                    recs.append(json.loads(line))
        keep = {f"d{s['drive']:05d}" for s in summaries[split]}
        for d in (root / split / "drives").glob("d*"):  # drives run in parallel past the size
            if d.name not in keep:
                shutil.rmtree(d)
        tmp = root / split / (INDEX_FILE + ".tmp")
        tmp.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in recs))
        os.replace(tmp, root / split / INDEX_FILE)
        out[split] = recs
    return out


def make_dataset(root: str | Path, req: DatasetRequest = DatasetRequest(), workers: int = 2, force: bool = False,
                 progress: bool = True, rules: LabelRules = LabelRules()) -> dict:
    """Make (or finish) a dataset in `root`; return its manifest."""
    req.validate()
    if workers < 1:
        raise DatasetError(f"--workers must be at least 1, not {workers}")
    root = Path(root)
    generator = generator_hash()
    _check_folder(root, req, generator, force)
    (root / MANIFEST_FILE).unlink(missing_ok=True)
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=req.train + req.val, desc=f"dataset {root.name}", unit="frame", smoothing=0.1)
    try:
        summaries = _schedule(root, req, rules, workers, bar)
    finally:
        if bar is not None:
            bar.close()
    records = _assemble(root, req, summaries)
    manifest = {"schema": SCHEMA_VERSION, "request": req.as_json(), "label_rules": asdict(rules),
                "counts": {s: split_counts(records[s]) for s in SPLITS},
                "seeds": {s: [x["seed"] for x in summaries[s]] for s in SPLITS},
                "candidates": {s: _drop_shares(summaries[s]) for s in SPLITS},
                "code_version": code_version(), "libraries": library_versions(), "generator": generator,
                "content_hash": content_hash(root),
                "generation_s": round(time.perf_counter() - t0, 2), "workers": workers}
    tmp = root / (MANIFEST_FILE + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    os.replace(tmp, root / MANIFEST_FILE)
    return manifest
