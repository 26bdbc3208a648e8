"""Suites: a TOML grid of towns x traffic x weather x commands x seeds, with thresholds.

This module reads and checks suite files and says what their episodes are; `batch` runs them.
"""
from __future__ import annotations

import itertools
import json
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from cosim.episode import EpisodeConfig
from scenario_suite.names import check_names
from scenario_suite.regression import METRICS


class SuiteError(ValueError):
    pass


_KEYS = {"name": str, "description": str, "agent": str, "transport": str, "towns": list, "commands": list,
         "traffic": list, "weather": list, "seeds": list, "max_sim_s": (int, float), "thresholds": dict,
         "tolerances": dict, "robustness": list, "nets": list, "split": str, "design": str, "track": str,
         "town_commands": dict, "agent_options": dict, "only_offered": bool}
_NET_KEYS = {"file": str, "name": str, "additional": list, "commands": list, "osm": str}
DESIGNS = ("product", "rotation")
_EXPECTED = {str: "a string", list: "a list", dict: "a table", (int, float): "a number", bool: "true or false"}
# thresholds: a suite fails (exit 1) when a summary figure is below a minimum or above a maximum
THRESHOLD_MIN = ("success_rate", "success_2m_rate", "driving_score")
THRESHOLD_MAX = ("collisions", "errors", "crashes", "red_light_runs", "offroad")
# tolerances of `suite compare`: how much worse than the baseline each of its metrics may get
TOLERANCE_KEYS = (*METRICS, "min_slice_episodes")
LIBRARY = Path(__file__).parent / "library"


def library_suites() -> dict[str, Path]:
    """The suites shipped with the package, by name (`lego-drive suite run smoke`)."""
    return {f.stem: f for f in sorted(LIBRARY.glob("*.toml"))}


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
    tolerances: dict = field(default_factory=dict)
    # instruction robustness: each episode also runs under a variant of its command of each of
    # these families (lego_drive.language.variants), same seed, judged against the original steps
    robustness: list[str] = field(default_factory=list)
    # your own nets beside (or instead of) the towns: {file, additional = [...], commands = [...]};
    # paths relative to the suite file, or `sumo:PATH` inside the installed eclipse-sumo wheel; an
    # entry's commands replace the suite's for that net (what the net can ground)
    nets: list[dict] = field(default_factory=list)
    # "dev" (tune here) or "test" (held out: scenario_suite.splits); every result records it
    split: str = "dev"
    # "product": every traffic x weather x seed for each place and command; "rotation": one episode per
    # seed, its look and traffic turning with the seed (and, for the traffic, with the place and command),
    # so every look meets every command at a fifth of the product's episodes
    design: str = "product"
    track: str = ""  # the observation track (lego_protocol.tracks); "" = the one the agent declares
    town_commands: dict = field(default_factory=dict)  # town -> the commands it runs instead of `commands`
    agent_options: dict = field(default_factory=dict)  # keyword arguments of the agent's factory
    # each place runs only those of its commands it can ground (`cosim.scenario.offered`): for towns
    # nobody listed by hand, generated ones (the places are built or loaded to find out)
    only_offered: bool = False

    def places(self) -> list[tuple[str, str | None, tuple[str, ...], list[str]]]:
        """(name, net file or None, additional files, commands) of every town and net."""
        out = [(t, None, (), self.town_commands.get(t) or self.commands) for t in self.towns]
        for n in self.nets:
            f = n["file"]
            out.append((n.get("name") or Path(f).name, f, tuple(n.get("additional", ())),
                        n.get("commands") or self.commands))
        if self.only_offered:
            out = [(name, net, adds, groundable(name, net, adds, cmds)) for name, net, adds, cmds in out]
        return out

    def with_imports(self) -> "Suite":
        """This suite with its `osm` nets imported into the town cache (netconvert; cached, and the
        same file gives byte-identical nets), ready to run."""
        from sumo_scenarios.osm_import import import_osm

        nets = []
        for n in self.nets:
            if n.get("osm") and not n["file"]:
                town = import_osm(n["osm"], n["name"])
                n = {**n, "file": str(town.net_file), "additional": [str(a) for a in town.additional_files]}
            nets.append(n)
        return replace(self, nets=nets)

    def episodes(self) -> list[tuple[str, EpisodeConfig]]:
        from lego_protocol.commands import parse_steps, step_spec

        places = self.places()
        steps = ({cmd: parse_steps(cmd) for *_, cmds in places for cmd in cmds} if self.robustness else {})
        out = []
        if self.design == "rotation":
            pairs = [(name, net, adds, cmd) for name, net, adds, cmds in places for cmd in cmds]
            combos = [(*pair, self.traffic[(j + c) % len(self.traffic)], self.weather[j % len(self.weather)], seed)
                      for c, pair in enumerate(pairs) for j, seed in enumerate(self.seeds)]
        else:
            combos = [(name, net, adds, cmd, traffic, weather, seed) for name, net, adds, cmds in places
                      for cmd, traffic, weather, seed in itertools.product(cmds, self.traffic, self.weather,
                                                                           self.seeds)]
        for town, net, adds, cmd, traffic, weather, seed in combos:
            eid = f"{town}|{cmd}|{traffic}|{weather}|{seed}"
            base = EpisodeConfig(town=town, net=net, additional=adds, net_name=town if net else "", command=cmd,
                                 traffic=traffic, weather=weather, seed=seed, max_sim_s=self.max_sim_s,
                                 track=self.track, run_id=f"suite-{len(out)}")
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
    """A suite file (or a library suite by name), every field checked before anything runs."""
    path = Path(path)
    lib = library_suites()
    if not path.exists() and str(path) in lib:
        path = lib[str(path)]
    return check_suite(Suite(**_read_raw(path, lib)), path)


def _read_raw(path: Path, lib: dict) -> dict:
    """The suite file's table, its keys and value types checked, the nets resolved."""
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SuiteError(f"suite file not found: {path} (the library has: {', '.join(lib)})") from None
    except tomllib.TOMLDecodeError as e:
        raise SuiteError(f"{path}: not valid TOML: {e}") from None
    for k, v in raw.items():
        if k not in _KEYS:
            raise SuiteError(f"{path}: unknown key {k!r}; known keys: {', '.join(_KEYS)}")
        if not isinstance(v, _KEYS[k]) or (isinstance(v, bool) and _KEYS[k] is not bool):
            raise SuiteError(f"{path}: {k} = {v!r}: expected {_EXPECTED[_KEYS[k]]}")
    for k in ("towns", "commands", "traffic", "weather", "robustness"):
        for i, v in enumerate(raw.get(k, [])):
            if not isinstance(v, str):
                raise SuiteError(f"{path}: {k}[{i}] = {v!r}: expected a string")
    for table, known in (("thresholds", THRESHOLD_MIN + THRESHOLD_MAX), ("tolerances", TOLERANCE_KEYS)):
        for k, v in raw.get(table, {}).items():
            if k not in known:
                raise SuiteError(f"{path}: {table}.{k}: unknown; known: {', '.join(known)}")
            if not isinstance(v, (int, float)) or isinstance(v, bool) or v < 0:
                raise SuiteError(f"{path}: {table}.{k} = {v!r}: expected a number >= 0")
    for town, cmds in raw.get("town_commands", {}).items():
        if town not in raw.get("towns", []):
            raise SuiteError(f"{path}: town_commands.{town}: not one of the suite's towns")
        if not isinstance(cmds, list) or not cmds or not all(isinstance(c, str) for c in cmds):
            raise SuiteError(f"{path}: town_commands.{town}: expected a list of commands")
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
    return raw


def groundable(town: str, net: str | None, additional: tuple, commands: list[str]) -> list[str]:
    """Those of `commands` whose every step the place offers a start for (`cosim.scenario.offered`)."""
    from cosim.scenario import offered
    from lego_protocol.commands import parse_steps
    from sumo_scenarios import resolve_town
    from sumo_scenarios.netmap import load_netmap

    have = offered(load_netmap(resolve_town(None if net else town, net, additional)))

    def key(step) -> str:
        return f"{step.kind}:{step.target}" if step.kind in ("stop_at", "slow_at") else step.kind
    return [c for c in commands if all(have.get(key(s), 0) > 0 for s in parse_steps(c))]


def check_suite(suite: Suite, path: Path | str = "suite") -> Suite:
    """Raise SuiteError naming the first field a run would fail on: names, seeds, the agent, the
    commands' steps, the design, the track and the split."""
    from cosim.looks import LOOK_NAMES
    from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM
    from sumo_scenarios.towns import check_town_names

    check_town_names(suite.towns, SuiteError, f"{path}: ")
    check_names(suite.traffic, DENSITIES_VEH_PER_LANE_KM, "traffic", SuiteError, f"{path}: ")
    check_names(suite.weather, LOOK_NAMES, "weather", SuiteError, f"{path}: ")
    for i, sd in enumerate(suite.seeds):
        if not isinstance(sd, int) or isinstance(sd, bool) or sd < 0:
            raise SuiteError(f"{path}: seeds[{i}] = {sd!r}: expected an integer >= 0")
    from scenario_suite.runner import TRANSPORTS

    if suite.transport not in TRANSPORTS:
        raise SuiteError(f"{path}: transport = {suite.transport!r}: expected {' or '.join(TRANSPORTS)}")
    from lego_drive.agents import AgentLoadError, check_options, resolve_factory

    try:
        resolve_factory(suite.agent)
        check_options(suite.agent, suite.agent_options)
    except AgentLoadError as e:
        raise SuiteError(f"{path}: agent = {suite.agent!r}: {e}") from None
    from cosim.episode import ConfigError

    try:
        EpisodeConfig(max_sim_s=suite.max_sim_s).validate()
    except ConfigError as e:
        raise SuiteError(f"{path}: {e}") from None
    from lego_protocol.commands import CommandError, parse_steps

    for where, cmds in [("commands", suite.commands)] + [(f"town_commands.{t}", c) for t, c in
                                                         suite.town_commands.items()] + \
            [(f"nets[{i}].commands", n.get("commands", [])) for i, n in enumerate(suite.nets)]:
        for c in cmds:  # the truth of every episode is the scenario's: its words must parse
            try:
                parse_steps(c)  # composites of known phrasings too
            except CommandError as e:
                raise SuiteError(f"{path}: {where}: {c!r} has no steps to judge it against ({e}); a suite "
                                 f"runs only commands `lego_protocol.commands` reads (robustness variants are "
                                 f"judged against these)") from None
    if suite.design not in DESIGNS:
        raise SuiteError(f"{path}: design = {suite.design!r}: expected one of {', '.join(DESIGNS)}")
    from lego_protocol.tracks import TRACKS

    if suite.track and suite.track not in TRACKS:
        raise SuiteError(f"{path}: track = {suite.track!r}: expected one of {', '.join(TRACKS)}")
    from scenario_suite.splits import check_split

    check_split(suite, SuiteError, f"{path}: ")
    check_track(suite, f"{path}: ")
    from lego_drive.language.variants import FAMILIES

    check_names(suite.robustness, FAMILIES, "robustness family", SuiteError, f"{path}: ")
    return suite


def with_overrides(suite: Suite, where: str, seeds: str = "", agent: str = "", agent_options: dict | None = None,
                   track: str = "") -> Suite:
    """`suite` with the command line's choices over the file's (`suite run --seeds 0,1 --agent ...`),
    checked again: a seed may not reach into the other split, nor an agent beyond the track."""
    from dataclasses import replace

    if seeds:
        try:
            suite = replace(suite, seeds=[int(x) for x in seeds.split(",") if x.strip()])
        except ValueError:
            raise SuiteError(f"--seeds must be comma-separated integers, not {seeds!r}") from None
    if agent:
        from lego_drive.agents import resolve_factory

        resolve_factory(agent)  # a bad name or import path: AgentLoadError
        suite = replace(suite, agent=agent)
    if agent_options:
        suite = replace(suite, agent_options={**suite.agent_options, **agent_options})
    from lego_drive.agents import check_options

    check_options(suite.agent, suite.agent_options)  # a misspelt threshold, a missing checkpoint: AgentLoadError
    if track:
        suite = replace(suite, track=track)
    from scenario_suite.splits import check_split

    check_split(suite, SuiteError, f"{where}: ")
    check_track(suite, f"{where}: ")
    return suite


def check_track(suite: Suite, where: str = "") -> None:
    """Refuse, before anything runs, a suite whose agent needs a richer track than the suite gives."""
    from lego_protocol.tracks import TrackError, resolve_track
    from scenario_suite.runner import AgentTraits

    try:
        resolve_track(suite.track, AgentTraits.of(suite.agent).track, suite.agent)
    except TrackError as e:
        raise SuiteError(f"{where}{e}") from None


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
    if ("file" in n) == ("osm" in n):
        raise SuiteError(f"{where}: give file = \"NET.net.xml\" or osm = \"MAP.osm\" (imported when the suite runs)")
    if "osm" in n:
        if "additional" in n or "name" not in n:
            raise SuiteError(f"{where}: an osm entry takes a name and no additional files (the import makes them)")
        out = {"osm": str(resolve_net_path(n["osm"], path.parent)), "file": "", "additional": []}
        if not Path(out["osm"]).is_file():
            raise SuiteError(f"{where}: file not found: {out['osm']}")
        if n.get("commands"):
            out["commands"] = list(n["commands"])
        out["name"] = n["name"]
        return out
    out = {"file": str(resolve_net_path(n["file"], path.parent)),
           "additional": [str(resolve_net_path(a, path.parent)) for a in n.get("additional", [])]}
    for f in [out["file"], *out["additional"]]:
        if not Path(f).is_file():
            raise SuiteError(f"{where}: file not found: {f}")
    if n.get("commands"):
        out["commands"] = list(n["commands"])
    out["name"] = n.get("name") or Path(out["file"]).name
    return out


def summarise(results: list[dict]) -> dict:
    n = len(results)

    def mean(key):
        vals = [r[key] for r in results if isinstance(r.get(key), (int, float))]
        return round(sum(vals) / len(vals), 4) if vals else None

    ok = sum(bool(r["success"]) for r in results)
    by_kind: dict[str, list[int]] = {}
    for r in results:
        k = r.get("command_kind", "?")
        by_kind.setdefault(k, [0, 0])
        by_kind[k][0] += bool(r["success"])
        by_kind[k][1] += 1
    infractions: dict[str, float] = {}
    for r in results:
        for k, v in (r.get("infractions") or {}).items():
            infractions[k] = round(infractions.get(k, 0) + v, 3)
    return {"episodes": n, "success_rate": ok / n if n else 0.0,
            "success_2m_rate": sum(bool(r.get("success_2m")) for r in results) / n if n else 0.0,
            "collisions": sum(int(r.get("collisions", 0)) for r in results),
            "red_light_runs": sum(int(r.get("red_light_runs", 0)) for r in results),
            "offroad": sum(bool(r.get("offroad")) for r in results),
            "errors": sum(r["termination"] == "error" for r in results),
            "crashes": sum(r["termination"] == "crash" for r in results),
            "driving_score": mean("driving_score"), "route_completion": mean("route_completion"),
            "infractions": infractions,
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
    for k, limit in sorted(thresholds.items()):
        v = summary.get(k)
        if v is None:
            continue
        if k in THRESHOLD_MIN and v < limit:
            fails.append(f"{k} {v:.3f} < {limit}")
        elif k in THRESHOLD_MAX and v > limit:
            fails.append(f"{k} {v} > {limit}")
    return fails


def finish_run(suite: Suite, out_dir: Path, results: list[dict]) -> tuple[dict, str, list[str]]:
    """(summary, tables, failed thresholds) of a finished run; writes `summary.json` and `tables.md`
    (success by kind x look and place x traffic, per split) to `out_dir`. Variants count only in
    the robustness summary."""
    from scenario_suite.tables import split_tables

    originals = [r for r in results if not variant_of(r["episode_id"])[1]]
    summary = summarise(originals)
    if suite.robustness:
        summary["robustness"] = robustness_summary(results)
    summary["split"], summary["track"] = suite.split, suite.track
    out_dir = Path(out_dir)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    tables = split_tables(originals, suite.agent)
    (out_dir / "tables.md").write_text(f"# {suite.name}\n\n{tables}\n")
    return summary, tables, check_thresholds(summary, suite.thresholds)
