"""The dataset: made small (64 train / 16 val frames), checked, loaded at two resolutions, resumed after SIGKILL."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lego_drive.data.dataset import LegoDriveDataset
from lego_drive.data.records import read_index, read_manifest
from scenario_suite.cli import main
from scenario_suite.dataset.check import check_dataset
from scenario_suite.dataset.make import DatasetRequest, drive_spec, make_dataset

SMALL = ["--train", "64", "--val", "16", "--seed", "3"]


@pytest.fixture
def small(small_dataset):
    return small_dataset


@pytest.mark.training
def test_small_dataset_has_its_sizes_and_checks_clean(small, capsys):
    m = read_manifest(small)
    assert m["counts"]["train"]["frames"] == 64 and m["counts"]["val"]["frames"] == 16
    assert len(read_index(small / "train")) == 64 and len(read_index(small / "val")) == 16
    rep = check_dataset(small)
    assert rep.bad == [] and rep.hash_ok
    assert main(["dataset", "check", str(small), "--quiet"]) == 0
    assert "0 bad records" in capsys.readouterr().out
    train_drives = {r["drive_seed"] for r in read_index(small / "train")}
    val_drives = {r["drive_seed"] for r in read_index(small / "val")}
    assert train_drives and val_drives and not train_drives & val_drives
    types = {c["type"] for r in read_index(small / "train") for c in r["commands"]}
    assert types == {"I", "II", "III"}


def test_frames_are_ten_metres_apart_four_near_the_goal_and_hold_what_the_issue_lists(small):
    recs = read_index(small / "train")
    by_drive: dict = {}
    for r in recs:
        by_drive.setdefault(r["drive"], []).append(r)
    gaps = []
    for rs in by_drive.values():
        xy = np.array([[r["ego_world"]["x_m"], r["ego_world"]["y_m"]] for r in rs])
        gaps += list(np.hypot(*np.diff(xy, axis=0).T))
    # one frame every 10 m travelled (straight-line gap), every 4 m in the last 30 m before the drive's goal
    assert gaps and min(gaps) >= 3.5
    assert any(g >= 9.0 for g in gaps) and any(g < 6.0 for g in gaps)
    r = recs[0]
    assert r["image"].endswith(".jpg") and r["lanes"]["ego"]["centre"] and "K" in r["camera"]
    c = r["commands"][0]
    assert {"kind", "target", "side"} <= set(c["steps"][0]) and c["goal"]["mode"] in ("stop", "pass", "slow")
    assert (small / "train" / c["mask"]).is_file()


def test_dataset_loads_at_two_resolutions(small):
    for w, h in ((640, 480), (160, 120)):
        ds = LegoDriveDataset(small, "val", w, h)
        assert len(ds) >= 16
        for i in range(0, len(ds), max(len(ds) // 5, 1)):
            it = ds[i]
            assert it["image"].shape == (3, h, w) and it["mask"].shape == (1, h, w)
            assert 0.0 <= float(it["image"].min()) and float(it["image"].max()) <= 1.0
            assert it["mask"].sum() > 0
            u, v = it["goal_px"].tolist()
            assert 0 <= u < w and 0 <= v < h
            win = it["mask"][0, max(int(round(v)) - 2, 0):int(round(v)) + 3, max(int(round(u)) - 2, 0):int(round(u)) + 3]
            assert win.sum() > 0, it["id"]
            assert it["lanes"].shape == (3, 41, 2) and bool(it["lanes_valid"][0])
            assert it["obstacles"].shape == (5, 8) and isinstance(it["text"], str)
    from torch.utils.data import DataLoader

    batch = next(iter(DataLoader(LegoDriveDataset(small, "train", 160, 120), batch_size=4)))
    assert batch["image"].shape == (4, 3, 120, 160) and len(batch["text"]) == 4


# The small dataset's content hash (64 / 16 frames, seed 3), pinned: a change to what the generator
# draws (the towns, the world, the oracle that drives it, the renderer, the labels) shows up here.
# When such a change is meant, re-pin it on purpose and say why in the commit.
# Re-pinned 2026-12-25 for the world's lane position in SUMO's length (035a036): the labels of 12 of
# the 80 frames changed (village's, on lanes drawn up to 0.4 m off their length: goals moved by at most
# 0.15 m; two of grid's by 2 mm).
PINNED_SMALL_HASH = "a854b3a08a4fa005b2ac00fecc51dd5ef6a1a8c8cdfa2c5ad51a4fa8c8176212"


@pytest.mark.training
def test_the_small_dataset_hash_is_pinned(small):
    assert read_manifest(small)["content_hash"] == PINNED_SMALL_HASH, "the dataset generator draws other data now"


@pytest.mark.training
def test_the_manifest_names_the_libraries_that_drew_the_frames(small):
    """The same commit draws other bytes with another OpenCV or numpy: the manifest says which drew it."""
    import cv2

    libs = read_manifest(small)["libraries"]
    assert libs["numpy"] == np.__version__ and libs["opencv-python-headless"].startswith(cv2.__version__)
    assert libs["eclipse-sumo"] != "not installed" and libs["python"] == ".".join(map(str, sys.version_info[:3]))
    # two machines with every version equal drew different bytes (docs/dataset.md): the CPU is named too
    assert libs["cpu"] and libs["opencv-cpu-features"] == cv2.getCPUFeaturesLine()


def test_the_generator_hash_covers_every_module_a_drive_runs():
    """A resumed dataset is refused when the code that draws it changed; code a drive imports but the
    hash leaves out would slip through (lego_protocol's geometry, which the oracle steers by, once did)."""
    code = ("import sys, json, scenario_suite.dataset.drive, scenario_suite.dataset.make;"
            "print(json.dumps(sorted(getattr(m, '__file__', None) or '' for m in list(sys.modules.values()))))")
    files = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    from scenario_suite.dataset import make

    src = make.Path(make.__file__).resolve().parents[2]
    ours = [str(make.Path(f).resolve().relative_to(src)) for f in files if f and make.Path(f).resolve().is_relative_to(src)]
    # package markers and the name checks that refuse a request (they draw nothing)
    uncovered = [f for f in ours if not any(f == p or f.startswith(p + "/") for p in make._GENERATOR_SOURCES)
                 and not f.endswith("__init__.py") and f != "scenario_suite/names.py"]
    assert len(ours) > 30 and uncovered == []


@pytest.mark.training
def test_same_seed_same_hash_with_one_worker(small, tmp_path):
    m = make_dataset(tmp_path / "again", DatasetRequest(train=64, val=16, seed=3), workers=1, progress=False)
    assert m["content_hash"] == read_manifest(small)["content_hash"]
    other = make_dataset(tmp_path / "other", DatasetRequest(train=8, val=8, seed=4), workers=1, progress=False)
    assert other["content_hash"] != m["content_hash"]


@pytest.mark.training
def test_sigkill_then_resume_gives_the_same_hash(small, tmp_path):
    root = tmp_path / "killed"
    cmd = [sys.executable, "-m", "scenario_suite.cli", "dataset", "make", "--out", str(root), *SMALL,
           "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        drives = list((root / "train" / "drives").glob("d*")) if (root / "train" / "drives").is_dir() else []
        if len(drives) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the workers die with it, mid-drive
    proc.wait(timeout=10)
    assert not (root / "manifest.json").exists()
    assert main(["dataset", "make", "--out", str(root), *SMALL, "--workers", "2", "--quiet"]) == 0
    assert read_manifest(root)["content_hash"] == read_manifest(small)["content_hash"]
    assert not list((root / "train" / "drives").glob(".tmp-*"))


@pytest.mark.parametrize("args, message", [
    (["--train", "0"], "positive"), (["--val", "-3"], "positive"), (["--towns", "gotham"], "unknown town"),
    (["--looks", "snow"], "unknown look"), (["--traffic", "jam"], "unknown traffic"),
])
def test_bad_requests_exit_2(tmp_path, capsys, args, message):
    assert main(["dataset", "make", "--out", str(tmp_path / "x"), *args, "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_folder_with_another_dataset_needs_force(small, tmp_path, capsys):
    root = tmp_path / "copy"
    shutil.copytree(small, root)
    assert main(["dataset", "make", "--out", str(root), "--train", "64", "--val", "16", "--seed", "4", "--quiet"]) == 2
    assert "different dataset" in capsys.readouterr().err and (root / "manifest.json").exists()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    assert main(["dataset", "make", "--out", str(tmp_path / "junk"), *SMALL, "--quiet"]) == 2
    assert (tmp_path / "junk" / "notes.txt").read_text() == "mine"
    assert main(["dataset", "check", str(tmp_path / "nowhere")]) == 2


@pytest.mark.training
def test_check_lists_bad_records(small, tmp_path, capsys):
    root = tmp_path / "broken"
    shutil.copytree(small, root)
    idx = root / "val" / "index.jsonl"
    recs = [json.loads(line) for line in idx.read_text().splitlines()]
    recs[0]["commands"][0]["goal"]["pixel"] = [1.0, 1.0]  # the sky corner, outside any goal mask
    del recs[1]["ego"]["speed_mps"]
    recs[2]["commands"][0]["goal"]["region_ego"] = [[-9, -1], [-8, -1], [-8, 1], [-9, 1]]  # behind the camera
    (root / "val" / recs[3]["image"]).write_bytes(b"not a jpeg")
    idx.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["dataset", "check", str(root), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "outside the goal mask" in err and "missing field 'speed_mps'" in err
    assert "empty mask" in err and "cannot be read" in err and "content hash" in err
    rep = check_dataset(root)
    assert {rid for rid, _ in rep.bad} == {recs[i]["id"] for i in range(4)}


def test_show_draws_a_grid(small, tmp_path):
    import cv2

    out = tmp_path / "show.png"
    assert main(["dataset", "show", str(small), "--out", str(out), "-n", "8"]) == 0
    img = cv2.imread(str(out))
    assert img.shape[1] == 4 * 320 and img.shape[0] > 2 * 200


def test_drive_specs_cycle_towns_densities_and_looks():
    req = DatasetRequest()
    specs = [drive_spec(req, "train", i) for i in range(120)]
    assert len({(s.town, s.traffic, s.look) for s in specs}) == 120
    assert len({s.seed for s in specs}) == 120
    assert drive_spec(req, "val", 0).seed != drive_spec(req, "train", 0).seed
