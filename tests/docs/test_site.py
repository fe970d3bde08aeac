"""The documentation site as a reader gets it: pages that render in a real browser, and no link,
image or video that points nowhere.

Needs the built site (``make docs``: ``docs/_build/html``) and, for the screenshots, Debian's
headless Chromium (``make browser``); without them the tests skip, saying which is missing.
``make test`` provides both.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Dict, List, Set, Tuple
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest
from PIL import Image

SITE = Path(__file__).resolve().parents[2] / "docs" / "_build" / "html"
#: a page whose screenshot has a pixel standard deviation below this is taken for blank
MIN_PIXEL_STD = 8.0
MAX_VIDEO_BYTES = 1_000_000
#: the flags this machine's closed network needs (no background connections, first-run pages)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars", "--window-size=1200,900")


def _site() -> Path:
    if not (SITE / "index.html").is_file():
        pytest.skip(f"the documentation site is not built ({SITE}/index.html is missing): run make docs")
    return SITE


def _chromium() -> str:
    path = shutil.which("chromium")
    if path is None:
        pytest.skip("headless Chromium is not installed (no chromium on PATH): run make browser")
    return path


class _Page(HTMLParser):
    """The references (tag, attribute, value) and the anchor ids of one HTML page."""

    REFS = {"a": ("href",), "link": ("href",), "img": ("src",), "script": ("src",), "iframe": ("src",),
            "video": ("src", "poster"), "source": ("src",), "audio": ("src",)}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: List[Tuple[str, str, str]] = []
        self.ids: Set[str] = set()
        self.tags: Dict[str, int] = {}

    def handle_starttag(self, tag: str, attrs: List[Tuple[str, str | None]]) -> None:
        self.tags[tag] = self.tags.get(tag, 0) + 1
        values = dict(attrs)
        for key in ("id", "name"):
            if values.get(key):
                self.ids.add(values[key])  # type: ignore[arg-type]
        for attr in self.REFS.get(tag, ()):
            if values.get(attr):
                self.refs.append((tag, attr, values[attr]))  # type: ignore[arg-type]


_PARSED: Dict[Path, _Page] = {}


def _parse(path: Path) -> _Page:
    if path not in _PARSED:
        page = _Page()
        page.feed(path.read_text(encoding="utf-8", errors="replace"))
        _PARSED[path] = page
    return _PARSED[path]


def _local_target(page: Path, ref: str) -> Tuple[Path, str] | None:
    """The file and fragment a reference of ``page`` points to, or None for an external one."""
    parts = urlsplit(ref)
    if parts.scheme or parts.netloc or ref.startswith("//"):
        return None  # http(s), mailto, data, javascript: not ours to check
    if not parts.path:
        return page, unquote(parts.fragment)
    target = (page.parent / unquote(parts.path)).resolve()
    if ref.endswith("/") or target.is_dir():
        target = target / "index.html"
    return target, unquote(parts.fragment)


@pytest.mark.parametrize("page", ["index.html", "_generated/tasks/Push.html"])
def test_page_renders_in_chromium(page: str, tmp_path: Path) -> None:
    site, chromium = _site(), _chromium()
    url = (site / page).as_uri()
    shot = tmp_path / "shot.png"
    run = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          f"--screenshot={shot}", url], capture_output=True, text=True, timeout=180,
                         env={**os.environ, "HOME": str(tmp_path)})
    assert shot.is_file(), f"Chromium wrote no screenshot of {url} (exit {run.returncode}): {run.stderr[-2000:]}"
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert pixels.shape[:2] == (900, 1200), f"unexpected screenshot size {pixels.shape}"
    assert pixels.std() > MIN_PIXEL_STD, f"the screenshot of {page} is blank (pixel std {pixels.std():.2f})"
    # more than a few colours: text, the navigation and, on a task page, the rendered scene
    assert len(np.unique(pixels.reshape(-1, 3)[::7], axis=0)) > 50, f"the screenshot of {page} shows almost nothing"


def test_no_broken_link_image_or_video() -> None:
    site = _site()
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 10, f"only {len(pages)} pages in {site}"
    broken: List[str] = []
    for page in pages:
        for tag, attr, ref in _parse(page).refs:
            target = _local_target(page, ref)
            if target is None:
                continue
            path, fragment = target
            where = f"{page.relative_to(site)}: <{tag} {attr}={ref!r}>"
            if site not in path.parents and path != site:
                broken.append(f"{where} points outside the site")
            elif not path.is_file():
                broken.append(f"{where}: no file {path}")
            elif fragment and path.suffix == ".html" and fragment not in _parse(path).ids:
                broken.append(f"{where}: no anchor #{fragment} in {path.relative_to(site)}")
    assert not broken, f"{len(broken)} broken reference(s):\n" + "\n".join(broken[:50])


def test_every_task_page_shows_its_image_and_video() -> None:
    site = _site()
    tasks = sorted(p for p in (site / "_generated" / "tasks").glob("*.html") if p.stem != "index")
    assert len(tasks) >= 8, f"expected a page per task, found {[p.stem for p in tasks]}"
    for page in tasks:
        parsed = _parse(page)
        images = [ref for tag, attr, ref in parsed.refs if tag == "img" and attr == "src"]
        videos = [ref for tag, attr, ref in parsed.refs if tag == "video" and attr == "src"]
        assert images, f"{page.name} has no image"
        assert len(videos) == 1, f"{page.name} has {len(videos)} videos, expected 1"
        video = _local_target(page, videos[0])
        assert video is not None and video[0].is_file(), f"{page.name}: missing video {videos[0]}"
        assert video[0].stat().st_size < MAX_VIDEO_BYTES, f"{page.name}: {video[0].name} is 1 MB or more"
        text = page.read_text(encoding="utf-8")
        for section in ("Observation", "Action", "Reward", "Parameters"):
            assert f">{section}<" in text, f"{page.name} lacks its {section} section"
