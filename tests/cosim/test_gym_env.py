"""LegoDrive-v0: the closed loop as a Gymnasium env."""
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cosim.gym_env  # noqa: F401  (registers LegoDrive-v0)


@pytest.mark.sim
@pytest.mark.parametrize("action", ["goal", "trajectory"])
def test_the_env_passes_the_checker(action):
    env = gymnasium.make("LegoDrive-v0", town="grid", command="Stop at the bus stop", action=action,
                         render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_driving_to_the_goal_is_rewarded_and_succeeds():
    env = gymnasium.make("LegoDrive-v0", town="grid", command="Keep the lane", traffic="empty", privileged=True)
    obs, info = env.reset(seed=0)
    assert obs["camera"].shape == (120, 160, 3) and obs["camera"].dtype == np.uint8
    total, done, steps = 0.0, False, 0
    while not done and steps < 100:
        gx, gy = obs["state"][-3:-1]  # the privileged goal, ego frame
        obs, r, terminated, truncated, info = env.step(np.array([gx, gy, 8.0], np.float32))
        total += r
        done = terminated or truncated
        steps += 1
    assert info["success"] and total > 5.0
    again, _ = env.reset(seed=0)
    first, _ = env.reset(seed=0)
    assert np.array_equal(again["camera"], first["camera"]) and np.array_equal(again["state"], first["state"])
    env.close()


def test_composite_commands_are_refused_clearly():
    with pytest.raises(ValueError, match="one atomic command"):
        gymnasium.make("LegoDrive-v0", command="Switch to the left lane, then keep the lane")


def test_any_agent_by_import_path_drives_the_env_with_plans():
    """action="plan": the env hands out the protocol's Observation on the agent's track and takes its Plan."""
    import gymnasium

    from lego_drive.agents import make_agent

    agent = make_agent("examples.lane_keeper:make")
    env = gymnasium.make("LegoDrive-v0", town="grid", command="Keep the lane", action="plan", track=agent.track,
                         width_px=320, height_px=240)
    try:
        _, info = env.reset(seed=0)
        first = info["observation"]
        assert first.track == "sensors" and first.snapshot.obstacles == [] and first.goal_hint is None
        with pytest.raises(ValueError, match="takes a lego_protocol.Plan"):
            env.step(np.zeros(3))
        for _ in range(40):
            _, _, terminated, truncated, info = env.step(agent(info["observation"]))
            if terminated or truncated:
                break
        assert info["success"], info
    finally:
        env.close()


def test_the_env_ends_a_blocked_episode_as_the_closed_loop_does():
    """The same checks as the loop (cosim.checks): standing still 30 s, not at a red light, is blocked."""
    from lego_protocol.messages import Plan

    # the village has no signals: waiting at a red light would pause the clock
    env = gymnasium.make("LegoDrive-v0", town="village", command="Keep the lane", traffic="empty", action="plan")
    try:
        env.reset(seed=0)
        t = np.linspace(0.0, 6.0, 13)
        stand = Plan("gym", 0, t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), stops=True)
        for n in range(1, 100):
            _, _, terminated, truncated, info = env.step(stand)
            if terminated or truncated:
                break
        assert terminated and info["termination"] == "blocked" and not info["success"], info
        assert info["infractions"]["blocked"] == 1 and ("blocked", "") in info["events"]
        assert 60 <= n <= 65  # 30 s at two env steps a second, from when the car came to rest
    finally:
        env.close()
