"""Videos of an episode (vilc_tasks.render) on robosuite's offscreen renderer: frames that show
the scene and the stiffness in effect, written as MP4 and GIF."""
import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

from vilc_tasks.agents import make_agent
from vilc_tasks.render import BAR_HEIGHT, episode_frames, render_episode, write_video


@pytest.fixture(scope="module")
def env():
    e = gym.make("vilc/Push-v0", render_mode="rgb_array")
    yield e
    e.close()


def bar_row(frame, dof=0):
    """The pixel row through the middle of DoF ``dof``'s bar, right of the labels."""
    top = frame.shape[0] - BAR_HEIGHT * 2 - 4
    return frame[top + dof * BAR_HEIGHT + BAR_HEIGHT // 2, 120:]


def test_frames_show_the_scene_and_the_stiffness_in_effect(env):
    stiff = episode_frames(env, make_agent("stiff"), seed=0, max_steps=4)
    compliant = episode_frames(env, make_agent("compliant"), seed=0, max_steps=4)
    assert len(stiff) == len(compliant) == 5 and stiff[0].shape == (360, 480, 3) and stiff[0].dtype == np.uint8
    scene = stiff[-1][: 360 - 2 * BAR_HEIGHT - 6]
    assert scene.std() > 20  # a rendered scene, not a blank image
    # K_max: a long red bar; K_min: a short blue one (after the first action)
    long_red = bar_row(stiff[-1])
    short_blue = bar_row(compliant[-1])
    red = (long_red[:, 0] > 200) & (long_red[:, 2] < 80)
    blue = (short_blue[:, 2] > 200) & (short_blue[:, 0] < 80)
    assert red.mean() > 0.9 and blue.sum() < 5 and blue.any()


def test_mp4_and_gif_round_trip(env, tmp_path):
    path = render_episode(env, make_agent("stiff"), tmp_path / "push.mp4", seed=1, max_steps=6)
    frames = imageio.mimread(path, memtest=False)
    assert len(frames) == 7 and frames[0].shape == (360, 480, 3)
    assert path.stat().st_size < 1_000_000
    gif = write_video(frames[:3], tmp_path / "push.gif", fps=5)
    assert len(imageio.mimread(gif)) == 3


def test_bad_input_is_named(env, tmp_path):
    with pytest.raises(ValueError, match="unknown video format '.avi'.*'.mp4', '.gif'"):
        write_video([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.avi")
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "x.mp4")
    plain = gym.make("vilc/Push-v0")
    try:
        with pytest.raises(ValueError, match="render_mode='rgb_array'"):
            episode_frames(plain, make_agent("stiff"))
    finally:
        plain.close()
    with pytest.raises(ValueError, match="every must be an int"):
        episode_frames(env, make_agent("stiff"), every=0)


def test_vilc_bench_video_writes_each_entrys_first_episode_and_leaves_the_record_alone(tmp_path):
    import json

    from vilc_tasks.bench.cli import main

    def run(out, *extra):
        argv = ["--tasks", "Push", "--agents", "stiff", "--seeds", "0", "--episodes", "1", "--out", str(out),
                "--no-progress", "--no-plots", *extra]
        assert main(argv) == 0
        return json.loads((out / "results.jsonl").read_text().splitlines()[0])

    with_video = run(tmp_path / "a", "--video", str(tmp_path / "videos"))
    without = run(tmp_path / "b")
    assert with_video["episodes"] == without["episodes"] and with_video["protocol"] == without["protocol"]
    (video,) = (tmp_path / "videos").rglob("*.mp4")
    assert "stiff" in video.name and "Push" in video.name and video.stat().st_size < 1_000_000
    assert len(imageio.mimread(video, memtest=False)) == with_video["episodes"][0]["length"] + 1
