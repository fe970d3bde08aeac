"""docs/generate.py's leaderboard videos: one per agent and task, grouped by task."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "_vilc_docs_generate", Path(__file__).resolve().parents[2] / "docs" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)


def test_experiment_pages_show_one_video_per_agent_and_task(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    videos, static = tmp_path / "videos", tmp_path / "static"
    folder = videos / "reference-ch10"
    folder.mkdir(parents=True)
    for name in ("devilc-vilc_Push-v0-seed3", "devilc-vilc_Push-v0-seed1", "tuned-vilc_Push-v0-seed0",
                 "sac-finetune-vilc_FallingObject-v0-seed2", "devilc-vilc_FallingObject-v0-seed10"):
        (folder / f"{name}.mp4").write_bytes(name.encode())
    monkeypatch.setattr(generate, "LEADERBOARD_VIDEOS", videos)
    monkeypatch.setattr(generate, "STATIC", static)
    assert generate._video_key(folder / "sac-finetune-vilc_FallingObject-v0-seed2.mp4") == (
        "vilc_FallingObject-v0", "sac-finetune", 2)
    text = "\n".join(generate.leaderboard_videos("reference-ch10"))
    shown = [line.strip("*") for line in text.splitlines() if line.startswith("**")]
    assert shown == ["devilc-vilc_FallingObject-v0-seed10", "sac-finetune-vilc_FallingObject-v0-seed2",
                     "devilc-vilc_Push-v0-seed1", "tuned-vilc_Push-v0-seed0"]  # the lowest seed of each
    assert text.index("### vilc/FallingObject-v0") < text.index("### vilc/Push-v0")
    assert (static / "leaderboard" / "reference-ch10" / "devilc-vilc_Push-v0-seed1.mp4").read_bytes() == \
        b"devilc-vilc_Push-v0-seed1"
    assert generate.leaderboard_videos("reference-ch9") == []
