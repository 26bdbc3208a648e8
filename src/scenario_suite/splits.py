"""The benchmark's splits: `dev`, where agents are tuned, and `test`, held out from everything.

- `dev`: the six built-in towns at seeds below `TEST_SEED_MIN` (the dev benchmark uses 0-99).
- `test`: the six towns at seeds from `TEST_SEED_MIN` on, and nets nothing here trains or tunes
  on: the real nets inside the eclipse-sumo wheel (`TEST_NETS`) and the OSM extract it ships
  (`TEST_OSM`), imported with `towns import-osm`'s rules.
- Generated towns (`gen:SEED`): seeds from `TEST_GEN_SEED_MIN` on are test towns; below it they
  are dev towns, and those from `UNSEEN_DEV_GEN_MIN` to it are dev towns no dataset draws: where a
  choice between training sets (how many generated towns the recipe takes) is made on towns none
  of them saw, without looking at a test figure.

A suite declares its split; `load_suite` refuses a dev suite that reaches into the test split
(a test seed or a test net) and a test suite that runs a town at a dev seed. The dataset
generator refuses the test nets. Every result records its split, and `suite compare` refuses to
compare runs of different splits.
"""
from __future__ import annotations

from pathlib import Path

SPLITS = ("dev", "test")
TEST_SEED_MIN = 10_000
DEV_SEEDS = range(0, 100)
TEST_GEN_SEED_MIN = 1000  # generated towns gen:1000 and up are held out for the test split
UNSEEN_DEV_GEN_MIN = 900  # gen:900 to gen:999: dev towns kept from every dataset (the `generated_unseen` suite)
# inside the eclipse-sumo wheel, relative to SUMO_HOME
TEST_NETS = ("tools/game/fkk_in/ingolstadt.net.xml.gz", "tools/game/fokr_bs_demo/fokr_bs.net.xml.gz",
             "tools/game/A10KW/osm.net.xml", "tools/game/DRT/osm.net.xml")
TEST_OSM = ("tools/game/racing/spreewaldring.osm",)


def _wheel_paths(rel: tuple[str, ...]) -> set[Path]:
    import sumo

    return {(Path(sumo.SUMO_HOME) / r).resolve() for r in rel}


def is_test_net(path: str | Path) -> bool:
    """Whether a net (or OSM) file is held out for the test split."""
    return Path(path).resolve() in _wheel_paths(TEST_NETS + TEST_OSM)


def _generated_seed(name: str) -> int | None:
    from sumo_scenarios.generate import parse_name

    gen = parse_name(name)
    return None if gen is None else gen[0]


def is_test_town(name: str) -> bool:
    """Whether a town name is a generated town the test split holds out."""
    seed = _generated_seed(name)
    return seed is not None and seed >= TEST_GEN_SEED_MIN


def is_unseen_dev_town(name: str) -> bool:
    """Whether a town name is a generated dev town that no dataset may draw."""
    seed = _generated_seed(name)
    return seed is not None and UNSEEN_DEV_GEN_MIN <= seed < TEST_GEN_SEED_MIN


def check_split(suite, error=ValueError, where: str = "") -> None:
    """Raise `error` if `suite`'s episodes do not all belong to its split."""
    if suite.split not in SPLITS:
        raise error(f"{where}split = {suite.split!r}: expected one of {', '.join(SPLITS)}")
    if suite.split == "dev":
        bad = [s for s in suite.seeds if s >= TEST_SEED_MIN]
        if bad:
            raise error(f"{where}seed {bad[0]} is a test seed (>= {TEST_SEED_MIN}): a dev suite tunes on seeds "
                        f"below it; declare split = \"test\" to measure on held-out seeds")
        held = [t for t in suite.towns if is_test_town(t)]
        if held:
            raise error(f"{where}town {held[0]!r} is a generated test town (seed >= {TEST_GEN_SEED_MIN}): a dev "
                        f"suite may not run it (declare split = \"test\")")
        held = [n["name"] for n in suite.nets if is_test_net(n.get("osm") or n["file"])]
        if held:
            raise error(f"{where}net {held[0]!r} is held out for the test split: a dev suite may not run it "
                        f"(declare split = \"test\")")
    elif suite.towns:
        from sumo_scenarios.generate import parse_name

        seen = [t for t in suite.towns if parse_name(t) is not None and not is_test_town(t)]
        if seen:
            raise error(f"{where}town {seen[0]!r} is a generated dev town: the test split runs generated towns "
                        f"from gen:{TEST_GEN_SEED_MIN} on")
        bad = [s for s in suite.seeds if s < TEST_SEED_MIN]
        if bad:
            raise error(f"{where}seed {bad[0]} is a dev seed: the test split runs the built-in towns at seeds "
                        f">= {TEST_SEED_MIN}")
