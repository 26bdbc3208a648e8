"""Users' agents by import path: `--agent package.module:factory`, options, the track they declare, clear errors."""
import json

import pytest

from cosim.episode import EpisodeConfig
from lego_drive.agents import AgentLoadError, make_agent
from scenario_suite.cli import main
from scenario_suite.runner import run_single

STEADY = "tests.agents.steady:make"


@pytest.mark.sim
def test_an_agent_by_import_path_drives_on_its_declared_track_in_process_and_over_zenoh(tmp_path):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", seed=3, max_sim_s=8.0, run_id="t-own")
    a = run_single(cfg, STEADY, "inproc", agent_options={"speed_mps": 6.0})
    z = run_single(cfg, STEADY, "zenoh", agent_options={"speed_mps": 6.0})
    assert a["track"] == z["track"] == "sensors" and not a["goal_hint"] and a["termination"] != "error", a
    assert a["n_plans"] > 10 and a["rejected_messages"] == z["rejected_messages"] == 0
    assert abs(a["mean_speed_mps"] - z["mean_speed_mps"]) < 1e-9 and a["final_goal_distance_m"] == z["final_goal_distance_m"]


@pytest.mark.sim
def test_options_reach_the_factory_from_the_command_line(tmp_path, capsys):
    speeds = {}
    for v in ("3.5", "9"):
        out = tmp_path / v
        assert main(["run", "--town", "grid", "--command", "Keep the lane", "--agent", STEADY, "--agent-option",
                     f"speed_mps={v}", "--transport", "inproc", "--max-sim-s", "6", "--out", str(out)]) == 0
        r = json.loads((out / "result.json").read_text())
        assert r["agent"] == STEADY and r["track"] == "sensors"
        speeds[v] = r["mean_speed_mps"]
    assert speeds["3.5"] < 5.0 < 8.0 < speeds["9"]  # the same spawn, driven at the speed each was given


@pytest.mark.parametrize("name, message", [
    ("tests.agents.nowhere:make", "cannot import 'tests.agents.nowhere'"),
    ("tests.agents.steady:missing", "has no 'missing'"),
    ("tests.agents.steady:raises", "its factory raised RuntimeError: no model here"),
    ("tests.agents.steady:not_an_agent", "returned int, not a callable"),
    ("pilot", "unknown agent 'pilot'"),
])
def test_a_bad_agent_is_a_clear_error_with_exit_2(name, message, capsys, tmp_path):
    with pytest.raises(AgentLoadError, match=message):
        make_agent(name)
    out = tmp_path / "run"
    assert main(["run", "--town", "grid", "--command", "Keep the lane", "--agent", name, "--transport", "inproc",
                 "--out", str(out)]) == 2
    assert message.split("'")[0] in capsys.readouterr().err and not out.exists()


@pytest.mark.sim
def test_a_suite_names_its_own_agent_and_options(tmp_path, capsys):
    f = tmp_path / "own.toml"
    f.write_text(f'name = "own"\nagent = "{STEADY}"\ntowns = ["village"]\ncommands = ["Keep the lane"]\n'
                 'seeds = [0, 1]\nmax_sim_s = 6.0\n[agent_options]\nspeed_mps = 2.0\n')
    assert main(["suite", "run", str(f), "--workers", "2", "--out", str(tmp_path / "r"), "--quiet", "--no-monitor"]) == 0
    rs = [json.loads(x) for x in (tmp_path / "r" / "results.jsonl").read_text().splitlines()]
    # at the default 8 m/s the mean would be above 6: the file's option reached the factory in the workers
    assert len(rs) == 2 and all(r["track"] == "sensors" and r["mean_speed_mps"] < 4.0 for r in rs)
    f.write_text(f.read_text().replace(STEADY, "tests.agents.steady:missing"))
    assert main(["suite", "run", str(f), "--out", str(tmp_path / "r2"), "--quiet"]) == 2
    assert "has no 'missing'" in capsys.readouterr().err
