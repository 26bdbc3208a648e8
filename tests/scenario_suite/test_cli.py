import json

import pytest

from scenario_suite.cli import main


def test_towns_list_json(capsys):
    assert main(["towns", "list", "--json"]) == 0
    from sumo_scenarios.towns import TOWNS_DIR

    builtin = sorted(p.name for p in TOWNS_DIR.iterdir() if (p / "town.toml").is_file())
    towns = [t for t in json.loads(capsys.readouterr().out) if t["name"] in builtin]  # not the OSM imports
    assert len(builtin) == len(towns) == 6
    for t in towns:
        assert t["bus_stops"] >= 2 and t["parking_areas"] >= 2
        assert all(t["pois"].get(k, 0) >= 1 for k in ("food_stall", "gas_station", "cafe"))


def test_towns_show_writes_a_picture(tmp_path):
    out = tmp_path / "suburb.png"
    assert main(["towns", "show", "suburb", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_render_writes_frame_labels_and_mask(tmp_path):
    out = tmp_path / "frame.png"
    assert main(["render", "--town", "grid", "--seed", "0", "--weather", "fog", "--out", str(out)]) == 0
    import cv2

    img = cv2.imread(str(out))
    lab = cv2.imread(str(tmp_path / "frame_labels.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape == (480, 640, 3) and lab.shape == (480, 640)
    assert (tmp_path / "frame_goal_mask.png").exists()


def test_run_inproc_writes_result(tmp_path, capsys):
    assert main(["run", "--town", "village", "--command", "Keep the lane", "--transport", "inproc",
                 "--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "result.json").read_text())
    for key in ("success", "success_2m", "final_goal_distance_m", "collisions", "offroad", "termination",
                "sim_seconds", "wall_seconds"):
        assert key in r
    assert r["termination"] in ("goal_reached", "timeout", "collision", "agent_timeout", "error")


@pytest.mark.sim
@pytest.mark.parametrize("argv,msg", [
    (["run", "--town", "atlantis", "--transport", "inproc"], "unknown town"),
    (["run", "--command", "Fly", "--transport", "inproc"], "refused: not a driving command"),
    (["suite", "run", "nope.toml"], "suite file not found"),
])
def test_bad_input_is_a_clear_error(argv, msg, capsys):
    assert main(argv) == 2
    assert msg in capsys.readouterr().err


def test_broken_suite_files_are_rejected(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ntowns = ["grid"]\ncommands = ["Keep the lane"]\nspeed = 3\n')
    assert main(["suite", "run", str(bad)]) == 2
    assert "unknown key 'speed'" in capsys.readouterr().err
    bad.write_text('name = "x"\ntowns = ["grid"\n')
    assert main(["suite", "run", str(bad)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


# the CLI, recording on exit which modules of the agent side it loaded
CLI_RECORDING_IMPORTS = ("import atexit, json, sys\nfrom scenario_suite.cli import main\n"
                         "atexit.register(lambda: open(sys.argv[1], 'w').write(json.dumps(sorted(m for m in sys.modules "
                         "if m.split('.')[0] in ('lego_drive', 'torch', 'transformers')))))\n"
                         "sys.exit(main(sys.argv[2:]))")


@pytest.mark.sim
def test_simulator_and_a_remote_agent_joined_with_its_grant(tmp_path):
    """The two-machine recipe of the README, on one machine: `run --remote-agent` writes the agent's
    grant, `agent --join` drives with it; a monitor joins with its own grant, read-only. The
    simulator loads nothing of the agent side: it learns what the agent reads from its ready status."""
    import os
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    loaded = tmp_path / "sim_modules.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    sim = subprocess.Popen([sys.executable, "-c", CLI_RECORDING_IMPORTS, str(loaded), "run", "--town", "grid",
                            "--command", "Keep the lane", "--remote-agent", "--agent-wait-s", "60", "--out", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    grant = out / "agent.grant.json"
    t0 = time.monotonic()
    while not grant.exists() and time.monotonic() - t0 < 60 and sim.poll() is None:
        time.sleep(0.1)
    assert grant.exists(), sim.communicate()[1]
    assert grant.stat().st_mode & 0o077 == 0 and (out / "monitor.grant.json").stat().st_mode & 0o077 == 0
    mon = subprocess.Popen([sys.executable, "-m", "scenario_suite.cli", "monitor", "--join",
                            str(out / "monitor.grant.json"), "--json", "--for-s", "60"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(1.0)
    agent = subprocess.run([sys.executable, "-m", "scenario_suite.cli", "agent", "--join", str(grant),
                            "--idle-timeout-s", "20"], capture_output=True, text=True, env=env, timeout=120)
    stdout, stderr = sim.communicate(timeout=120)
    assert sim.returncode == 0 and agent.returncode == 0, stderr + agent.stderr
    assert "lego-drive monitor --join" in stdout and "lego-drive agent --join" in stdout
    r = json.loads((out / "result.json").read_text())
    assert r["success"] and r["rejected_messages"] == 0
    assert json.loads(loaded.read_text()) == []  # no lego_drive, torch or transformers in the simulator
    assert (r["agent"], r["track"], r["goal_hint"]) == ("oracle", "privileged", True)  # as the agent declared
    lines = [json.loads(x) for x in mon.communicate(timeout=60)[0].splitlines()]
    kinds = {x["msg"] for x in lines}
    assert {"observation", "plan", "sim_status"} <= kinds and lines[-1] == {**lines[-1], "state": "done"}
    assert sum(x["msg"] == "observation" for x in lines) == r["n_plans"] or sum(
        x["msg"] == "observation" for x in lines) == r["n_plans"] + 1


def test_a_listener_off_loopback_without_tls_is_refused(capsys):
    assert main(["run", "--town", "grid", "--listen", "tcp/0.0.0.0:47111", "--out", "/tmp/never"]) == 2
    assert "without TLS" in capsys.readouterr().err


def test_every_command_is_a_module_with_register_and_run():
    """One module per command: its arguments (`register`) beside what it does (`run`)."""
    import argparse

    from scenario_suite.cli import COMMANDS, build_parser

    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    assert len(COMMANDS) == len(sub.choices) == 15
    for module in COMMANDS:
        name = module.__name__.rsplit(".", 1)[1]
        assert callable(module.register) and callable(module.run), name
        assert sub.choices[name].get_default("fn") is module.run, name


def test_suite_overrides_are_checked_by_the_library(tmp_path):
    from scenario_suite.suite import SuiteError, load_suite, with_overrides

    smoke = load_suite("smoke")
    s = with_overrides(smoke, "smoke", seeds="3, 4", agent="planner", agent_options={"iterations": 5})
    assert s.seeds == [3, 4] and s.agent == "planner" and s.agent_options == {"iterations": 5}
    assert smoke.seeds == [0, 1]  # the loaded suite is left as it was
    with pytest.raises(SuiteError, match="comma-separated integers"):
        with_overrides(smoke, "smoke", seeds="0,x")
    assert main(["suite", "run", "smoke", "--seeds", "0,x", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()  # refused before anything was written
