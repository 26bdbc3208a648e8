"""Co-simulation: the libsumo world, the camera renderer, goal annotation, the episode loop and
the simulator's side of the transport. What crosses to the agent is `lego_protocol`.

Only `cosim.world` (and what drives it: `cosim.episode`, `cosim.preview`) imports libsumo.
"""
