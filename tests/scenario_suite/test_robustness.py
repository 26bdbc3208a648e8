"""The instruction-robustness option of suites: variants on the same seeds, judged against the original steps."""
import pytest

from lego_protocol.commands import parse_steps
from scenario_suite.batch import run_suite
from scenario_suite.suite import SuiteError, command_variants, load_suite, robustness_summary


def test_variants_are_deterministic_and_keep_the_original_steps(tmp_path):
    f = tmp_path / "rob.toml"
    f.write_text('name = "rob"\nagent = "lego-drive"\ntowns = ["grid"]\ncommands = ["Stop at the bus stop"]\n'
                 'robustness = ["paraphrase", "ambiguity", "noise", "misleading"]\n')
    eps = load_suite(f).episodes()
    assert [e.rsplit("|", 1)[1] for e, _ in eps[1:]] == ["paraphrase", "ambiguity", "noise", "misleading"]
    assert all(c.steps == ("stop_bus_stop",) and c.seed == eps[0][1].seed for _, c in eps[1:])
    steps = parse_steps("Stop at the bus stop")
    assert command_variants("Stop at the bus stop", steps, ["noise"], 0) == command_variants(
        "Stop at the bus stop", steps, ["noise"], 0)
    f.write_text(f.read_text().replace('"noise"', '"sarcasm"'))
    with pytest.raises(SuiteError, match="robustness family"):
        load_suite(f)


@pytest.mark.sim
def test_misleading_and_ambiguous_variants_are_refused_and_counted(tmp_path):
    f = tmp_path / "rob.toml"
    f.write_text('name = "rob"\nagent = "lego-drive"\ntowns = ["grid"]\ncommands = ["Switch to the left lane"]\n'
                 'max_sim_s = 3.0\nrobustness = ["ambiguity", "misleading"]\n')
    results = run_suite(load_suite(f), tmp_path / "out", progress=False)
    assert len(results) == 3 and results[0]["termination"] != "refused"
    rob = robustness_summary(results)
    assert rob["misleading"]["refused"] == 1 and rob["misleading"]["refused_or_safe"] == 1.0
    assert rob["ambiguity"]["refused"] == 1  # "Switch to the lane": which way?
