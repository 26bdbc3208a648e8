"""The benchmark's tables: success per command kind and look, and per place and traffic, per split.

`lego-drive suite run` prints them and writes them to the run folder's `tables.md`; the
README's headline figures are these tables' `test` rows.
"""
from __future__ import annotations

from collections import defaultdict

from cosim.looks import LOOK_NAMES
from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM


def _cell(rs: list[dict]) -> str:
    if not rs:
        return ""
    ok = sum(bool(r.get("success")) for r in rs)
    return f"{ok}/{len(rs)} ({100 * ok / len(rs):.0f} %)"


def _grid(results: list[dict], row: str, col: str, cols: list[str], title: str) -> list[str]:
    by: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for r in results:
        by[str(r.get(row, "?"))][str(r.get(col, "?"))].append(r)
    cols = [c for c in cols if any(c in v for v in by.values())]
    lines = [f"| {title} | " + " | ".join(cols) + " | all |", "|---" * (len(cols) + 2) + "|"]
    for key in sorted(by):
        cells = [_cell(by[key].get(c, [])) for c in cols]
        lines.append(f"| {key} | " + " | ".join(cells) + f" | {_cell([r for v in by[key].values() for r in v])} |")
    lines.append("| **all** | " + " | ".join(_cell([r for r in results if str(r.get(col)) == c]) for c in cols)
                 + f" | **{_cell(results)}** |")
    return lines


def split_tables(results: list[dict], agent: str = "") -> str:
    """Markdown: for each split, success by command kind x look and by place x traffic, and the
    infractions that matter most."""
    out = []
    for split in sorted({r.get("split") or "dev" for r in results}):
        rs = [r for r in results if (r.get("split") or "dev") == split]
        tracks = sorted({r.get("track") or "privileged" for r in rs})
        coll = sum(int(r.get("collisions") or 0) for r in rs)
        errors = sum(r.get("termination") in ("error", "crash") for r in rs)
        inf = {k: sum(int((r.get("infractions") or {}).get(k) or 0) for r in rs)
               for k in ("collisions_pedestrian", "collisions_cyclist", "crossing_not_yielded")}
        out += [f"## {split} split: {agent or rs[0].get('agent', '')}, track {', '.join(tracks)}", "",
                f"{len(rs)} episodes, success {_cell(rs)}, {coll} collisions ({inf['collisions_pedestrian']} with "
                f"a person, {inf['collisions_cyclist']} with a cyclist), {errors} errors or crashes, "
                f"{sum(bool(r.get('offroad')) for r in rs)} off road, "
                f"{sum(int(r.get('red_light_runs') or 0) for r in rs)} red lights run, "
                f"{inf['crossing_not_yielded']} crossings not yielded", ""]
        out += _grid(rs, "command_kind", "weather", list(LOOK_NAMES), "kind \\ look") + [""]
        out += _grid(rs, "town", "traffic", list(DENSITIES_VEH_PER_LANE_KM), "place \\ traffic") + [""]
    return "\n".join(out)
