"""Sphinx configuration of the vilc-tasks documentation (Markdown pages through MyST, furo theme).

Build with ``make docs`` (``python docs/generate.py``, then ``sphinx-build -W --keep-going -b html
docs docs/_build/html``). Every build regenerates the pages read off the registries
(:func:`generate.write_pages`, no simulation); the images and videos are rendered by
``docs/generate.py`` when missing.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))

import generate  # noqa: E402  (docs/generate.py)

import vilc_tasks  # noqa: E402

generate.write_pages()


def _drop_stale_api_pages() -> None:
    """autosummary writes a page per module listed in api.md into _generated/api/; a page of a module
    no longer listed would be a document outside every toctree (a warning), so it goes."""
    listed = set(re.findall(r"^\s+(vilc_tasks[\w.]*)\s*$", (DOCS / "api.md").read_text(encoding="utf-8"), re.M))
    for page in (DOCS / "_generated" / "api").glob("*.rst"):
        if page.stem not in listed:
            page.unlink()


_drop_stale_api_pages()

project = "vilc-tasks"
author = "vilc-tasks developers"
copyright = "vilc-tasks developers"
release = version = vilc_tasks.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# the generated fragments that pages include (agents.md, controllers.md) are not pages of their own
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "_generated/*.md"]
templates_path = ["_templates"]

# MyST: ``#slug`` links to headings down to level 6 (the leaderboard's claims section is level 3)
myst_heading_anchors = 6
myst_enable_extensions = ["colon_fence"]

# the API reference: Google-style docstrings, members in source order
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
# third-party docstrings (gymnasium's Env.step, ...) are not ours to render
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}

html_theme = "furo"
html_title = f"vilc-tasks {release}"
html_static_path = ["_generated/static"]  # media/<task>.png and .mp4, made by docs/generate.py
html_show_sourcelink = False
html_copy_source = False

# --- links of included files that point outside the documentation --------------------------
LEADERBOARD_README = (ROOT / "leaderboard" / "reference" / "README.md").resolve()
_CHAPTER_LINK = re.compile(r"\]\((reference-[\w-]+)/leaderboard\.md\)")


def _leaderboard_links(app, relative_path, parent_docname, content) -> None:
    """In the included leaderboard README, a chapter's ``leaderboard.md`` is its generated page."""
    if Path(app.srcdir, relative_path).resolve() != LEADERBOARD_README:
        return
    content[0] = _CHAPTER_LINK.sub(lambda m: f"](/_generated/leaderboard/{m.group(1)}.md)", content[0])


def _page_links(app, docname, source) -> None:
    """docs/headroom.md links the leaderboard README: in the site that is the leaderboard page."""
    source[0] = source[0].replace("](../leaderboard/reference/README.md)", "](/leaderboard.md)")


def setup(app):
    app.connect("include-read", _leaderboard_links)
    app.connect("source-read", _page_links)
    return {"parallel_read_safe": True}
