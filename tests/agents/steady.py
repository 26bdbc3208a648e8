"""Agents for the tests of `--agent package.module:factory` (imported by path, also by the agent process)."""
import numpy as np

from lego_protocol.messages import Plan


class Steady:
    """Drives straight on along its heading at a fixed speed, reading nothing but its own speed."""

    track = "sensors"
    reads_goal_hint = False
    wants_frames = False

    def __init__(self, speed_mps: float = 8.0):
        self.speed_mps = float(speed_mps)
        self.seen_tracks: set[str] = set()

    def __call__(self, obs) -> Plan:
        self.seen_tracks.add(obs.track)
        t = np.linspace(0.0, 6.0, 61)
        v = np.full_like(t, self.speed_mps)
        return Plan(obs.run_id, obs.step, t, self.speed_mps * t, np.zeros_like(t), v, agent="steady")


def make(**options):
    return Steady(**options)


def raises(**options):
    raise RuntimeError("no model here")


def not_an_agent(**options):
    return 42
