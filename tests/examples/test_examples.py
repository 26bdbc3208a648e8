"""The examples in examples/ drive through the README's own command, in process and over zenoh alike."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.result import TIMING_KEYS
from scenario_suite.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.sim
@pytest.mark.parametrize("agent, command, track", [
    ("examples.lane_keeper:make", "Keep the lane", "sensors"),
    ("examples.planner_agent:make", "Switch to the left lane", "privileged"),
])
def test_an_example_succeeds_over_zenoh_and_in_process_with_the_same_result(agent, command, track, tmp_path):
    results = {}
    for transport in ("zenoh", "inproc"):
        out = tmp_path / transport
        assert main(["run", "--town", "grid", "--command", command, "--agent", agent, "--transport", transport,
                     "--out", str(out)]) == 0
        r = json.loads((out / "result.json").read_text())
        results[transport] = {k: v for k, v in r.items() if k not in TIMING_KEYS + ("transport",)}
    z = results["zenoh"]
    assert z["success"] and z["collisions"] == 0 and z["track"] == track and z["rejected_messages"] == 0, z
    assert results["inproc"] == z


def test_the_examples_stay_short_and_import_only_the_protocol_and_lego_drive():
    for path in EXAMPLES.glob("*.py"):
        text = path.read_text()
        if path.name != "__init__.py":
            code = [ln for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]
            assert len(code) <= 40, f"{path.name}: {len(code)} lines of code (docstrings count)"
        assert "import cosim" not in text and "from cosim" not in text and "scenario_suite" not in text


@pytest.mark.sim
def test_the_lane_keeper_runs_from_the_lego_drive_script_in_a_checkout(tmp_path):
    """`lego-drive` puts its own folder first on the path, not the checkout: the agent is found anyway."""
    script = Path(sys.executable).parent / "lego-drive"
    out = tmp_path / "run"
    run = subprocess.run([str(script), "run", "--town", "village", "--command", "Keep the lane", "--agent",
                          "examples.lane_keeper:make", "--transport", "inproc", "--out", str(out)],
                         cwd=EXAMPLES.parent, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert json.loads((out / "result.json").read_text())["success"]
