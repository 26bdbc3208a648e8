"""The agent side: goal network, planner, training, agents. Runs without a simulator."""
