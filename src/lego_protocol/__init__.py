"""What an agent needs to speak to the LeGo-Drive simulator, and nothing of the simulator.

Messages (`Observation` in, `Plan` out, statuses, events, progress), the snapshot an
observation carries, the camera model, the command kinds and steps, the observation tracks,
one versioned codec with strict decoding, the zenoh key layout, the grant a client joins
with, and the client itself (`AgentClient`, `MonitorClient`). It imports numpy, msgpack and
zenoh only; docs/protocol.md and docs/protocol.schema.json publish the wire format for agents
in any language.
"""
from lego_protocol.camera import CameraModel
from lego_protocol.codec import DecodeError, Decoder, decode, encode
from lego_protocol.messages import (PROTOCOL_VERSION, EpisodeEvent, GoalHint, Observation, Plan, Progress,
                                    Status)
from lego_protocol.snapshot import (CrossingAhead, EgoState, Landmark, LaneLine, Obstacle, Snapshot,
                                    TrafficLightAhead)
from lego_protocol.tracks import TRACKS

__all__ = ["CameraModel", "DecodeError", "Decoder", "decode", "encode", "PROTOCOL_VERSION", "EpisodeEvent",
           "GoalHint", "Observation", "Plan", "Progress", "Status", "EgoState", "Landmark", "LaneLine", "Obstacle",
           "Snapshot", "TrafficLightAhead", "CrossingAhead", "TRACKS"]
