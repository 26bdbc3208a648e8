"""numpy's and torch's kernels are AVX2's on any x86-64: AVX-512's drew other dataset bytes."""
import json
import os
import platform
import subprocess
import sys

from scenario_suite.kernels import X86_PINS, kernels_in_use, pin_kernels


def test_the_pins_are_set_where_unset_on_x86_only_and_a_users_own_value_wins():
    env = {}
    assert pin_kernels(env, "x86_64") == X86_PINS and env == X86_PINS
    mine = {"ATEN_CPU_CAPABILITY": "default"}
    assert pin_kernels(mine, "AMD64")["ATEN_CPU_CAPABILITY"] == "default"
    assert mine["NPY_DISABLE_CPU_FEATURES"] == X86_PINS["NPY_DISABLE_CPU_FEATURES"]
    other = {}
    assert pin_kernels(other, "aarch64") == {} and other == {}  # x86's names mean nothing there


def test_the_command_runs_no_avx512_kernel_even_when_started_without_the_pins():
    env = {k: v for k, v in os.environ.items() if k not in X86_PINS}
    code = ("import scenario_suite.cli, json; from scenario_suite.kernels import kernels_in_use; "
            "print(json.dumps(kernels_in_use()))")
    used = json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout)
    assert not used["torch"].startswith("AVX512"), used
    assert not {"X86_V4", "AVX512_ICL", "AVX512_SPR"} & set(used["numpy"]), used
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert used["onednn_max_isa"] == "AVX2", used  # torch's convolutions choose their kernels apart


def test_the_test_process_itself_runs_the_pinned_kernels():
    used = kernels_in_use()
    assert not {"X86_V4", "AVX512_ICL", "AVX512_SPR"} & set(used["numpy"]), used
    assert not used["torch"].startswith("AVX512"), used
