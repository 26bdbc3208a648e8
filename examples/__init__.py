"""Agents of one's own, each a factory `make(**options) -> agent(observation) -> Plan` (README, "Your own agent")."""
