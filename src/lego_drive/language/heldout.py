"""Scoring an understander on the held-out phrasings (`heldout.toml`)."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

HELDOUT = Path(__file__).resolve().parent / "heldout.toml"


@dataclass(frozen=True)
class Case:
    text: str
    steps: tuple[tuple[str, str, str], ...]
    refuse: bool


def load_cases(path: str | Path = HELDOUT) -> list[Case]:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"cannot read held-out phrasings {path}: {e}") from e
    cases = []
    for i, c in enumerate(raw.get("case", [])):
        if "text" not in c or ("steps" in c) == bool(c.get("refuse")):
            raise ValueError(f"{path}: case {i} needs `text` and either `steps` or `refuse = true`")
        cases.append(Case(c["text"], tuple(tuple(s) for s in c.get("steps", [])), bool(c.get("refuse"))))
    return cases


def score(understand, cases: list[Case]) -> dict:
    """Exact step sequences on the commands, refusals on the refusals; the misses listed."""
    rows = []
    for c in cases:
        u = understand(c.text)
        ok = u.refused if c.refuse else (not u.refused and tuple(u.step_tuples()) == c.steps)
        rows.append({"text": c.text, "ok": ok, "want": "refuse" if c.refuse else [list(s) for s in c.steps],
                     "got": "refuse: " + u.reason if u.refused else [list(s) for s in u.step_tuples()]})
    cmds = [r for r, c in zip(rows, cases) if not c.refuse]
    refs = [r for r, c in zip(rows, cases) if c.refuse]
    comp = [r for r, c in zip(rows, cases) if len(c.steps) > 1]
    rate = lambda rs: round(sum(r["ok"] for r in rs) / max(len(rs), 1), 4)  # noqa: E731
    return {"n": len(rows), "exact_steps": rate(cmds), "n_commands": len(cmds), "composite_exact": rate(comp),
            "n_composite": len(comp), "refused": rate(refs), "n_refusals": len(refs),
            "false_refusals": sum(1 for r in cmds if isinstance(r["got"], str)),
            "misses": [r for r in rows if not r["ok"]]}
