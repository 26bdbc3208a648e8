from scenario_suite.kernels import pin_kernels

pin_kernels()  # as the `lego-drive` command does, before anything imports numpy or torch

import pytest  # noqa: E402

from cosim.episode import TownAssets  # noqa: E402


@pytest.fixture(scope="session")
def town_assets():
    """Town assets loaded once per test session, by name."""
    cache: dict[str, TownAssets] = {}

    def get(name: str) -> TownAssets:
        if name not in cache:
            cache[name] = TownAssets.load(name)
        return cache[name]

    return get


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """The issue's small dataset (64 train / 16 val frames), made once per test session with 2 workers."""
    from scenario_suite.cli import main

    root = tmp_path_factory.mktemp("ds") / "small"
    assert main(["dataset", "make", "--out", str(root), "--train", "64", "--val", "16", "--seed", "3",
                 "--workers", "2", "--quiet"]) == 0
    return root


@pytest.fixture(scope="session")
def minilm():
    from lego_drive.text import MiniLMEncoder

    return MiniLMEncoder()
