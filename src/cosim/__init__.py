"""Co-simulation: the libsumo world, the camera renderer, goal annotation, messages, transport.

Only `cosim.world` (and what uses it: `cosim.episode`) imports libsumo, so the agent's
process can import `cosim.messages`, `cosim.camera` and `cosim.commands` without a simulator.
"""
