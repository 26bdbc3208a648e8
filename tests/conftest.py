import pytest

from cosim.episode import TownAssets


@pytest.fixture(scope="session")
def town_assets():
    """Town assets loaded once per test session, by name."""
    cache: dict[str, TownAssets] = {}

    def get(name: str) -> TownAssets:
        if name not in cache:
            cache[name] = TownAssets.load(name)
        return cache[name]

    return get
