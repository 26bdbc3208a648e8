"""Checking user-given names (towns, densities, looks) against the known ones, with the list in the error."""
from __future__ import annotations


def check_names(values, known, what: str, error: type[Exception], where: str = "") -> None:
    """Raise `error` naming the first of `values` not in `known`, and what is known."""
    for v in values:
        if v not in known:
            raise error(f"{where}unknown {what} {v!r}; known: {', '.join(sorted(known))}")
