"""Videos of what happens in an episode, with the stiffness drawn into each frame.

:func:`episode_frames` runs one episode of a policy on an env made with
``render_mode="rgb_array"`` (robosuite: offscreen EGL; ManiSkill: SAPIEN) and returns its
frames, each with a bar per adapted DoF at the bottom: its length and colour (blue = the
lower bound, red = the upper) show where the stiffness in effect (or a force gain) stands
between ``action_low`` and ``action_high``, on the task's own (linear or log) action map,
with its value written beside it. :func:`write_video` writes frames as MP4 (H.264 through
imageio-ffmpeg) or GIF; :func:`render_episode` does both::

    env = gym.make("vilc/Push-v0", render_mode="rgb_array")
    render_episode(env, make_agent("stiff"), "push.mp4", seed=0)
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, List, Mapping, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from PIL import Image, ImageDraw

#: a policy: an agent of the package (``act(obs, info)``, ``reset()``, bound to the env by its
#: first use) or any callable from the observation to a normalised action
Policy = Union[Any, Callable[[np.ndarray], np.ndarray]]
VIDEO_SUFFIXES = (".mp4", ".gif")
BAR_HEIGHT = 14  # px of one DoF's bar
LOW_COLOUR, HIGH_COLOUR = np.array([40, 90, 230]), np.array([230, 50, 40])


def _act(policy: Policy, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
    if hasattr(policy, "act"):
        return np.asarray(policy.act(obs, info))
    return np.asarray(policy(obs))


def _in_effect(env: gym.Env, obs: np.ndarray) -> np.ndarray:
    base = env.unwrapped
    part = "stiffness" if base.action_kind == "stiffness" else "force_gains"
    return np.asarray(obs[base.obs_layout[part]], dtype=float)


def _position(base: Any, values: np.ndarray) -> np.ndarray:
    """Where ``values`` stand between the action bounds, in [0, 1], on the task's action map."""
    low, high = np.asarray(base.action_low, dtype=float), np.asarray(base.action_high, dtype=float)
    if base.action_map == "log":
        return np.clip(np.log(values / low) / np.log(high / low), 0.0, 1.0)
    return np.clip((values - low) / (high - low), 0.0, 1.0)


def draw_stiffness(frame: np.ndarray, names: Sequence[str], values: np.ndarray, position: np.ndarray,
                   unit: str = "N/m") -> np.ndarray:
    """``frame`` (H, W, 3 uint8) with one bar per DoF along its bottom edge.

    Args:
        names: the DoFs' names (e.g. ``("x", "y")``).
        values: their values (stiffness in N/m, or gains).
        position: where each stands between its bounds, in [0, 1] (bar length and colour).
        unit: written after each value.
    """
    image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(image)
    width, height = image.size
    label_width, top = 120, height - BAR_HEIGHT * len(names) - 4
    draw.rectangle([0, top - 2, width, height], fill=(20, 20, 20))
    for i, (name, value, p) in enumerate(zip(names, values, position)):
        y = top + i * BAR_HEIGHT
        colour = tuple(int(c) for c in (1.0 - p) * LOW_COLOUR + p * HIGH_COLOUR)
        draw.rectangle([label_width, y + 2, label_width + max(1, int(p * (width - label_width - 4))),
                        y + BAR_HEIGHT - 2], fill=colour)
        draw.text((4, y + 1), f"{name} {value:8.4g} {unit}", fill=(240, 240, 240))
    return np.asarray(image)


def episode_frames(env: gym.Env, policy: Policy, seed: int = 0, max_steps: Optional[int] = None,
                   every: int = 1, stiffness_bar: bool = True) -> List[np.ndarray]:
    """Frames (H, W, 3 uint8) of one episode of ``policy`` from reset seed ``seed``.

    Args:
        env: a vilc env made with ``render_mode="rgb_array"``.
        policy: an agent (trained, loaded, or a baseline: bound here if it is not yet) or a
            callable obs -> action.
        max_steps: stop after this many policy steps (default: the episode's end).
        every: keep every ``every``-th step's frame (the first and last always).
        stiffness_bar: draw the stiffness (or gains) in effect at the bottom.

    Raises:
        ValueError: an env without ``render_mode="rgb_array"``, or ``every`` < 1.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(f"the env renders with render_mode={getattr(env, 'render_mode', None)!r}: make it with "
                         "gym.make(task_id, render_mode='rgb_array')")
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"every must be an int of at least 1, got {every!r}")
    base = env.unwrapped
    if hasattr(policy, "act") and getattr(policy, "binding", None) is None and hasattr(policy, "bind"):
        policy.bind(env, seed)
    if getattr(policy, "privileged", False):
        policy.plan_episode(env, seed)
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    unit = "N/m" if base.action_kind == "stiffness" else ""
    frames: List[np.ndarray] = []

    def keep(step: int, last: bool) -> None:
        if step % every and not last:
            return
        frame = np.asarray(env.render())
        if stiffness_bar:
            values = _in_effect(env, obs)
            frame = draw_stiffness(frame, base.adapted_dofs, values, _position(base, values), unit)
        frames.append(frame)

    keep(0, False)
    step, done = 0, False
    while not done and (max_steps is None or step < max_steps):
        obs, _, terminated, truncated, info = env.step(_act(policy, obs, info))
        step += 1
        done = terminated or truncated
        keep(step, done or step == max_steps)
    return frames


def write_video(frames: Sequence[np.ndarray], path: Union[str, Path], fps: float = 10.0) -> Path:
    """Write ``frames`` to ``path``: ``.mp4`` (H.264, yuv420p) or ``.gif``; returns the path.

    Raises:
        ValueError: another suffix, no frames or a non-positive ``fps``.
    """
    import imageio.v2 as imageio  # imageio-ffmpeg ships its own ffmpeg binary

    path = Path(path)
    if path.suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"unknown video format {path.suffix!r}; valid ones are {list(VIDEO_SUFFIXES)}")
    if not frames:
        raise ValueError("no frames to write")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        imageio.mimsave(path, list(frames), duration=1000.0 / fps, loop=0)
    else:
        # H.264 needs even sides: crop a pixel where one is odd
        even = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]
        imageio.mimsave(path, even, fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=1)
    return path


def render_episode(env: gym.Env, policy: Policy, path: Union[str, Path], seed: int = 0,
                   fps: Optional[float] = None, max_steps: Optional[int] = None, every: int = 1,
                   stiffness_bar: bool = True) -> Path:
    """:func:`episode_frames` written by :func:`write_video` at ``fps`` (default: the control
    rate over ``every``, i.e. real time); returns the path."""
    frames = episode_frames(env, policy, seed=seed, max_steps=max_steps, every=every, stiffness_bar=stiffness_bar)
    rate = fps if fps is not None else 1.0 / (float(getattr(env.unwrapped, "control_dt", 0.1)) * every)
    return write_video(frames, path, fps=rate)
