"""Town sources, their deterministic build into SUMO networks, and traffic demand.

This package is the bottom layer: it knows SUMO's file formats and binaries, never libsumo.
"""
from sumo_scenarios.towns import Town, TownError, list_town_names, resolve_town

__all__ = ["Town", "TownError", "list_town_names", "resolve_town"]
