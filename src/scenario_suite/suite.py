"""Suites: a TOML grid of towns x traffic x weather x commands x seeds, run as a batch.

Results are appended to `results.jsonl` one episode per line as they finish, so a killed
run resumes where it stopped: episodes whose id is already in the file are skipped.
"""
from __future__ import annotations

import itertools
import json
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path

from cosim.episode import EpisodeConfig
from scenario_suite.names import check_names


class SuiteError(ValueError):
    pass


_KEYS = {"name": str, "description": str, "agent": str, "transport": str, "towns": list, "commands": list,
         "traffic": list, "weather": list, "seeds": list, "max_sim_s": (int, float), "thresholds": dict,
         "robustness": list, "nets": list}
_NET_KEYS = {"file": str, "name": str, "additional": list, "commands": list}


@dataclass
class Suite:
    name: str
    towns: list[str]
    commands: list[str]
    traffic: list[str] = field(default_factory=lambda: ["light"])
    weather: list[str] = field(default_factory=lambda: ["day"])
    seeds: list[int] = field(default_factory=lambda: [0])
    agent: str = "oracle"
    transport: str = "inproc"
    max_sim_s: float = 60.0
    description: str = ""
    thresholds: dict = field(default_factory=dict)
    # instruction robustness: each episode also runs under a variant of its command of each of
    # these families (lego_drive.language.variants), same seed, judged against the original steps
    robustness: list[str] = field(default_factory=list)
    # your own nets beside (or instead of) the towns: {file, additional = [...], commands = [...]};
    # paths relative to the suite file, or `sumo:PATH` inside the installed eclipse-sumo wheel; an
    # entry's commands replace the suite's for that net (what the net can ground)
    nets: list[dict] = field(default_factory=list)

    def places(self) -> list[tuple[str, str | None, tuple[str, ...], list[str]]]:
        """(name, net file or None, additional files, commands) of every town and net."""
        out = [(t, None, (), self.commands) for t in self.towns]
        for n in self.nets:
            f = n["file"]
            out.append((n.get("name") or Path(f).name, f, tuple(n.get("additional", ())),
                        n.get("commands") or self.commands))
        return out

    def episodes(self) -> list[tuple[str, EpisodeConfig]]:
        from cosim.commands import parse_steps, step_spec

        places = self.places()
        steps = ({cmd: parse_steps(cmd) for *_, cmds in places for cmd in cmds} if self.robustness else {})
        out = []
        combos = [(name, net, adds, cmd, traffic, weather, seed) for name, net, adds, cmds in places
                  for cmd, traffic, weather, seed in itertools.product(cmds, self.traffic, self.weather, self.seeds)]
        for town, net, adds, cmd, traffic, weather, seed in combos:
            eid = f"{town}|{cmd}|{traffic}|{weather}|{seed}"
            base = EpisodeConfig(town=town, net=net, additional=adds, net_name=town if net else "", command=cmd,
                                 traffic=traffic, weather=weather, seed=seed, max_sim_s=self.max_sim_s,
                                 run_id=f"suite-{len(out)}")
            out.append((eid, base))
            for fam, text in command_variants(cmd, steps.get(cmd, []), self.robustness, seed):
                out.append((f"{eid}|{fam}", replace(base, command=text, steps=tuple(map(step_spec, steps[cmd])),
                                                    run_id=f"suite-{len(out)}")))
        return out


def variant_of(episode_id: str) -> tuple[str, str]:
    """(the original episode's id, the variant family) of an episode id; ("", "") for an original."""
    parts = episode_id.split("|")
    return ("|".join(parts[:5]), parts[5]) if len(parts) == 6 else ("", "")


def command_variants(command: str, steps: list, families: list[str], seed: int) -> list[tuple[str, str]]:
    """(family, text) of each family's variant of `command` (whose `steps` are AtomicCommands), seeded
    by the episode's seed and the family, so a rerun or a resumed run asks the same."""
    if not families:
        return []
    import zlib

    import numpy as np

    from lego_drive.language.variants import variants

    steps = [(c.kind, c.target, c.side) for c in steps]
    out = []
    for fam in families:
        rng = np.random.default_rng([seed, zlib.crc32(f"{fam}|{command}".encode())])
        texts = variants(command, steps, fam, rng)
        if texts:
            out.append((fam, texts[0]))
    return out


def load_suite(path: str | Path) -> Suite:
    from cosim.looks import LOOK_NAMES
    from sumo_scenarios import list_town_names
    from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM

    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SuiteError(f"suite file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise SuiteError(f"{path}: not valid TOML: {e}") from None
    for k, v in raw.items():
        if k not in _KEYS:
            raise SuiteError(f"{path}: unknown key {k!r}; known keys: {', '.join(_KEYS)}")
        if not isinstance(v, _KEYS[k]):
            raise SuiteError(f"{path}: {k} has the wrong type ({type(v).__name__})")
    for k in ("name", "commands"):
        if k not in raw:
            raise SuiteError(f"{path}: missing required key {k!r}")
    if not raw.get("towns") and not raw.get("nets"):
        raise SuiteError(f"{path}: give towns = [...] or nets = [{{file = ...}}] (or both)")
    raw.setdefault("towns", [])
    raw["nets"] = [_net_entry(path, i, n) for i, n in enumerate(raw.get("nets", []))]
    names = [n["name"] for n in raw["nets"]] + list(raw["towns"])
    for nm in names:
        if names.count(nm) > 1:
            raise SuiteError(f"{path}: two places are called {nm!r}: give the nets a name = \"...\" each")
    suite = Suite(**raw)
    check_names(suite.towns, list_town_names(), "town", SuiteError, f"{path}: ")
    check_names(suite.traffic, DENSITIES_VEH_PER_LANE_KM, "traffic", SuiteError, f"{path}: ")
    check_names(suite.weather, LOOK_NAMES, "weather", SuiteError, f"{path}: ")
    if not all(isinstance(s, int) for s in suite.seeds):
        raise SuiteError(f"{path}: seeds must be integers")
    from cosim.commands import parse_steps

    for c in suite.commands + [c for n in suite.nets for c in n.get("commands", [])]:
        parse_steps(c)  # composites of known phrasings too; raises CommandError with examples
    from lego_drive.language.variants import FAMILIES

    check_names(suite.robustness, FAMILIES, "robustness family", SuiteError, f"{path}: ")
    return suite


def resolve_net_path(spec: str, base: Path) -> Path:
    """`sumo:tools/game/...` inside the installed eclipse-sumo wheel, else relative to `base`."""
    if spec.startswith("sumo:"):
        import sumo

        return Path(sumo.SUMO_HOME) / spec[len("sumo:"):]
    p = Path(spec).expanduser()
    return p if p.is_absolute() else base / p


def _net_entry(path: Path, i: int, n) -> dict:
    where = f"{path}: nets[{i}]"
    if not isinstance(n, dict):
        raise SuiteError(f"{where} must be a table like {{file = \"my.net.xml\"}}")
    for k, v in n.items():
        if k not in _NET_KEYS:
            raise SuiteError(f"{where}: unknown key {k!r}; known keys: {', '.join(_NET_KEYS)}")
        if not isinstance(v, _NET_KEYS[k]):
            raise SuiteError(f"{where}: {k} has the wrong type ({type(v).__name__})")
    if "file" not in n:
        raise SuiteError(f"{where}: missing required key 'file'")
    out = {"file": str(resolve_net_path(n["file"], path.parent)),
           "additional": [str(resolve_net_path(a, path.parent)) for a in n.get("additional", [])]}
    for f in [out["file"], *out["additional"]]:
        if not Path(f).is_file():
            raise SuiteError(f"{where}: file not found: {f}")
    if n.get("commands"):
        out["commands"] = list(n["commands"])
    out["name"] = n.get("name") or Path(out["file"]).name
    return out


@lru_cache(maxsize=8)
def _assets(town: str, net: str | None = None, additional: tuple[str, ...] = ()):
    """Town (or net) assets of this worker process (each pool worker loads one once)."""
    from cosim.episode import TownAssets

    return TownAssets.load(None if net else town, net, additional)


def _run_one(eid: str, cfg: EpisodeConfig, agent: str, transport: str) -> dict:
    from scenario_suite.runner import run_single

    result = run_single(cfg, agent, transport, assets=_assets(cfg.town, cfg.net, tuple(cfg.additional)))
    result["episode_id"] = eid
    return result


def run_suite(suite: Suite, out_dir: Path, workers: int = 1, progress: bool = True) -> list[dict]:
    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.jsonl"
    done: dict[str, dict] = {}
    if results_path.exists():
        for line in results_path.read_text().splitlines():
            try:
                r = json.loads(line)
                done[r["episode_id"]] = r
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut short by a kill: that episode runs again
    todo = [(eid, cfg) for eid, cfg in suite.episodes() if eid not in done]
    (out_dir / "suite.json").write_text(json.dumps({"name": suite.name, "episodes": len(suite.episodes())}))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=suite.name, unit="episode")
    with open(results_path, "a") as fh:
        if workers <= 1:
            for eid, cfg in todo:
                r = _run_one(eid, cfg, suite.agent, suite.transport)
                fh.write(json.dumps(r, sort_keys=True) + "\n")
                fh.flush()
                done[eid] = r
                if bar:
                    bar.update()
        else:
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
                futs = [pool.submit(_run_one, eid, cfg, suite.agent, suite.transport) for eid, cfg in todo]
                for f in as_completed(futs):
                    r = f.result()
                    fh.write(json.dumps(r, sort_keys=True) + "\n")
                    fh.flush()
                    done[r["episode_id"]] = r
                    if bar:
                        bar.update()
    if bar:
        bar.close()
    order = [eid for eid, _ in suite.episodes()]
    return [done[e] for e in order]


def summarise(results: list[dict]) -> dict:
    n = len(results)
    ok = sum(bool(r["success"]) for r in results)
    by_kind: dict[str, list[int]] = {}
    for r in results:
        k = r.get("command_kind", "?")
        by_kind.setdefault(k, [0, 0])
        by_kind[k][0] += bool(r["success"])
        by_kind[k][1] += 1
    return {"episodes": n, "success_rate": ok / n if n else 0.0,
            "success_2m_rate": sum(bool(r.get("success_2m")) for r in results) / n if n else 0.0,
            "collisions": sum(int(r.get("collisions", 0)) for r in results),
            "red_light_runs": sum(int(r.get("red_light_runs", 0)) for r in results),
            "errors": sum(r["termination"] == "error" for r in results),
            "by_kind": {k: {"success": a, "episodes": b} for k, (a, b) in sorted(by_kind.items())}}


def robustness_summary(results: list[dict]) -> dict:
    """Per variant family: success against the same episodes under the original command, the drop
    in points, and for misleading variants the share refused or driven safely (no collision,
    off-road or red-light run)."""
    by_id = {r["episode_id"]: r for r in results}
    fams: dict[str, list[tuple[dict, dict]]] = {}
    for eid, r in by_id.items():
        base_id, fam = variant_of(eid)
        if fam and base_id in by_id:
            fams.setdefault(fam, []).append((by_id[base_id], r))
    out = {}
    for fam, pairs in sorted(fams.items()):
        base = sum(bool(b["success"]) for b, _ in pairs) / len(pairs)
        var = sum(bool(v["success"]) for _, v in pairs) / len(pairs)
        row = {"episodes": len(pairs), "original_success": round(base, 4), "variant_success": round(var, 4),
               "drop_points": round(100 * (base - var), 1),
               "refused": sum(v["termination"] == "refused" for _, v in pairs)}
        if fam == "misleading":
            safe = sum(v["termination"] == "refused" or (not v.get("collisions") and not v.get("offroad")
                                                         and not v.get("red_light_runs")) for _, v in pairs)
            row["refused_or_safe"] = round(safe / len(pairs), 4)
        out[fam] = row
    return out


def check_thresholds(summary: dict, thresholds: dict) -> list[str]:
    fails = []
    if "success_rate" in thresholds and summary["success_rate"] < thresholds["success_rate"]:
        fails.append(f"success rate {summary['success_rate']:.3f} < {thresholds['success_rate']}")
    if "collisions" in thresholds and summary["collisions"] > thresholds["collisions"]:
        fails.append(f"{summary['collisions']} collisions > {thresholds['collisions']}")
    return fails
