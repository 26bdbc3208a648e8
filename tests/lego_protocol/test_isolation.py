"""The protocol is all an agent needs: importing it (and the agent side) loads no simulator."""
import json
import subprocess
import sys

import pytest

# imports every module of a package in a fresh interpreter and prints the top-level names of the
# third-party and project modules that are then loaded (the standard library aside)
WALK = """
import importlib, json, pkgutil, sys
pkg = importlib.import_module(sys.argv[1])
for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
    importlib.import_module(m.name)
top = {name.split(".")[0] for name in sys.modules}
print(json.dumps(sorted(t for t in top if t not in sys.stdlib_module_names and not t.startswith("_"))))
"""


def loaded_by(package: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", WALK, package], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_the_protocol_imports_numpy_msgpack_and_zenoh_only():
    # cython_runtime: the module Cython's extensions (msgpack's) register
    assert loaded_by("lego_protocol") <= {"lego_protocol", "numpy", "msgpack", "zenoh", "cython_runtime"}


@pytest.mark.slow
def test_the_agent_side_imports_no_simulator():
    loaded = loaded_by("lego_drive")
    assert "lego_protocol" in loaded and "torch" in loaded  # it did import the agents
    assert not loaded & {"cosim", "sumo_scenarios", "scenario_suite", "libsumo", "traci", "sumolib", "sumo"}
