"""The agent file format: a NumPy ``.npz`` archive (no pickle, so loading runs no code).

One JSON entry ``__meta__`` holds the agent name, class, version, config and binding;
the other entries are the agent's learnt arrays. :meth:`Agent.save
<vilc_tasks.agents.base.Agent.save>` and :meth:`Agent.load <vilc_tasks.agents.base.Agent.load>`
use :func:`write_agent_file` and :func:`read_agent_file`.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Mapping, Tuple, Union

import numpy as np

FILE_FORMAT = "vilc-agent"
FILE_FORMAT_VERSION = 1
META_KEY = "__meta__"
#: the entries of ``__meta__`` every agent file has
REQUIRED_META = ("format", "format_version", "agent", "class", "version", "config", "binding")

PathLike = Union[str, Path]


def write_agent_file(path: PathLike, meta: Mapping[str, Any], arrays: Mapping[str, Any]) -> None:
    """Write ``meta`` (JSON-serialisable; ``format`` and ``format_version`` are added) and
    ``arrays`` to ``path`` (the name is used as given: no ``.npz`` is appended)."""
    meta = {"format": FILE_FORMAT, "format_version": FILE_FORMAT_VERSION, **meta}
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    if META_KEY in arrays:
        raise ValueError(f"array name {META_KEY!r} is reserved")
    # A file object stops np.savez from appending ".npz" to the caller's name.
    with open(path, "wb") as fh:
        np.savez(fh, **{META_KEY: np.array(json.dumps(meta))}, **arrays)


def read_agent_file(path: Path) -> Tuple[Dict[str, Any], Dict[str, np.ndarray]]:
    """Read meta and arrays; every way a file can be unreadable becomes a ValueError
    (a missing file: FileNotFoundError)."""
    if not path.is_file():
        raise FileNotFoundError(f"no agent file at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile) or META_KEY not in data.files:
                raise ValueError(f"no {META_KEY!r} entry")
            meta = json.loads(str(data[META_KEY]))
            arrays = {k: np.array(data[k]) for k in data.files if k != META_KEY}
    # Damaged archives fail in many ways (BadZipFile, CRC, zlib, NotImplementedError for a
    # garbled compression method, ...); to the caller they all mean "this file is corrupt".
    except Exception as exc:
        raise ValueError(f"{path}: not a readable {FILE_FORMAT} file (corrupt or truncated?): {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: {META_KEY} is not a JSON object")
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"{path}: not a {FILE_FORMAT} file: its metadata lacks {missing}")
    if meta["format"] != FILE_FORMAT:
        raise ValueError(f"{path}: format {meta['format']!r}, expected {FILE_FORMAT!r}")
    if not isinstance(meta["format_version"], int) or meta["format_version"] > FILE_FORMAT_VERSION:
        raise ValueError(
            f"{path}: file format version {meta['format_version']!r}; this code reads up to {FILE_FORMAT_VERSION}"
        )
    return meta, arrays


__all__ = ["FILE_FORMAT", "FILE_FORMAT_VERSION", "META_KEY", "REQUIRED_META", "PathLike", "read_agent_file",
           "write_agent_file"]
