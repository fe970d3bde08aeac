"""Videos of an episode (vilc_tasks.render) on ManiSkill: SAPIEN's renderer through our gym id."""
import gymnasium as gym
import numpy as np

from vilc_tasks.agents import make_agent
from vilc_tasks.render import BAR_HEIGHT, render_episode


def test_a_maniskill_episode_renders_to_mp4(tmp_path):
    import imageio.v2 as imageio

    env = gym.make("vilc/FallingObject-v0", backend="maniskill", render_mode="rgb_array")
    try:
        path = render_episode(env, make_agent("stiff"), tmp_path / "falling.mp4", seed=0, max_steps=3)
    finally:
        env.close()
    frames = imageio.mimread(path, memtest=False)
    assert len(frames) == 4
    scene = np.asarray(frames[-1])[: -2 * BAR_HEIGHT - 6]
    assert scene.std() > 10  # SAPIEN drew something, not a blank frame
