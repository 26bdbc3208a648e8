"""MCAP recordings: `record` joins a live run as a monitor; `run --record` records its own."""
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim.episode import EpisodeConfig
from scenario_suite.cli import main
from scenario_suite.record import TOPICS, summarise_mcap
from scenario_suite.runner import ZenohOptions, run_single

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}


@pytest.mark.sim
def test_record_joins_a_live_run_and_reads_back(tmp_path, capsys):
    box = {}

    def ready(sim):
        box["monitor"] = sim.write_grant("monitor", tmp_path / "monitor.grant.json")
        box["agent"] = sim.write_grant("agent", tmp_path / "agent.grant.json")

    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0, run_id="rec-1")
    th = threading.Thread(target=lambda: box.setdefault("r", run_single(
        cfg, "oracle", "zenoh", zenoh=ZenohOptions(remote_agent=True, agent_wait_s=60), on_sim_ready=ready)))
    th.start()
    while "agent" not in box:
        time.sleep(0.05)
    out = tmp_path / "live.mcap"
    rec = threading.Thread(target=lambda: box.setdefault("rc", main(["record", "--join", str(box["monitor"]),
                                                                      "--out", str(out), "--for-s", "120"])))
    rec.start()
    time.sleep(1.0)
    agent = subprocess.run([sys.executable, "-m", "scenario_suite.cli", "agent", "--join", str(box["agent"]),
                            "--options", '{"wants_frames": true}', "--idle-timeout-s", "20"],
                           capture_output=True, text=True, env=ENV, timeout=120)
    th.join(timeout=120)
    rec.join(timeout=30)
    assert agent.returncode == 0, agent.stderr
    r = box["r"]
    assert r["success"] and box["rc"] == 0
    s = summarise_mcap(out)
    ch = s["channels"]
    assert set(ch) == set(TOPICS)
    assert ch["/camera"]["schema"] == "foxglove.CompressedImage" and ch["/camera"]["encoding"] == "json"
    n = r["n_plans"]  # plans the simulator drove on; the agent may have answered one more at the end
    frames = ch["/camera"]["messages"]
    assert frames in (n, n + 1) and all(ch[t]["messages"] == frames for t in ("/tf", "/ego", "/obstacles"))
    assert n <= ch["/plan"]["messages"] == ch["/goal"]["messages"] <= frames
    assert s["events"].get("started") == 1 and s["events"].get("terminated") == 1
    assert 19.0 < s["start_s"] < s["end_s"] <= 20.0 + r["sim_seconds"] + 0.5
    assert main(["replay", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["messages"] == s["messages"]


def test_replay_of_a_file_that_is_not_mcap_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello")
    assert main(["replay", str(bad)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


def test_run_record_inproc(tmp_path):
    out = tmp_path / "ep.mcap"
    assert main(["run", "--town", "village", "--command", "Keep the lane", "--transport", "inproc",
                 "--record", str(out)]) == 0
    s = summarise_mcap(out)
    assert s["channels"]["/camera"]["messages"] == s["channels"]["/plan"]["messages"] > 5
    import base64

    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        _, _, msg = next(make_reader(fh).iter_messages(topics=["/camera"]))
    img = json.loads(msg.data)
    assert img["format"] == "jpeg" and base64.b64decode(img["data"])[:2] == b"\xff\xd8"


def test_run_record_has_the_label_image_of_each_frame(tmp_path):
    import base64

    import cv2
    import numpy as np
    from mcap.reader import make_reader

    from cosim import labels as L

    out = tmp_path / "ep.mcap"
    assert main(["run", "--town", "downtown", "--command", "Keep the lane", "--traffic", "medium",
                 "--transport", "inproc", "--record", str(out)]) == 0
    s = summarise_mcap(out)
    assert s["channels"]["/camera/labels"]["schema"] == "foxglove.CompressedImage"
    assert s["channels"]["/camera/labels"]["messages"] == s["channels"]["/camera"]["messages"] > 5
    seen = set()
    with open(out, "rb") as fh:
        for _, _, msg in make_reader(fh).iter_messages(topics=["/camera/labels"]):
            m = json.loads(msg.data)
            assert m["format"] == "png" and m["frame_id"] == "camera"
            rgb = cv2.imdecode(np.frombuffer(base64.b64decode(m["data"]), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
            assert rgb.shape == (480, 640, 3)
            seen |= {tuple(c) for c in np.unique(rgb.reshape(-1, 3), axis=0)}
    colour = {rgb: label for label, rgb in L.PALETTE.items()}
    assert seen <= set(colour), "every pixel is a label's colour"
    classes = {colour[c] for c in seen}
    assert {L.SKY, L.ROAD, L.SIDEWALK, L.BUILDING} <= classes


@pytest.mark.sim
def test_run_video_writes_camera_beside_top_down(tmp_path):
    import cv2

    assert main(["run", "--town", "grid", "--command", "Stop at the bus stop", "--traffic", "medium",
                 "--transport", "inproc", "--video", "--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "result.json").read_text())
    cap = cv2.VideoCapture(str(tmp_path / "episode.mp4"))
    n, first = 0, None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        first = frame if first is None else first
        n += 1
    assert n == r["video_frames"] == round(r["sim_seconds"] / 0.1)
    assert first.shape[0] == 480 and first.shape[1] > 640  # the camera, and the top-down beside it
    assert main(["run", "--town", "grid", "--transport", "inproc", "--video"]) == 2  # needs --out
