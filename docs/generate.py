"""Generate the documentation's pages and media into ``docs/_generated/``.

The pages are read off the package's registries, so a new task, controller or agent shows up in
the site by itself:

- one page per gymnasium id of :data:`vilc_tasks.TASK_IDS` (its task card, observation layout,
  action, reward and a parameters table from its ``TaskParams`` dataclass), with an image and a
  short video;
- the controllers' config tables, from :data:`vilc_tasks.controllers.registry.CONTROLLERS`;
- the agents' table and options, from the agent registry's lookup functions;
- one page per experiment folder of the reference leaderboard (``leaderboard/reference/``).

Usage::

    python docs/generate.py            # the pages, then every image and video that is missing
    python docs/generate.py --pages    # the pages only (what docs/conf.py runs at every build)
    python docs/generate.py --force    # the pages, and every image and video rendered again

An image is the frame robosuite renders after ``reset(seed=0)``; a video is 20-40 steps of the
``stiff`` baseline from the same seed (:func:`vilc_tasks.render.render_episode`, the stiffness in
effect drawn at the bottom). A file is written only when its text changes, so an unchanged page
does not make Sphinx read it again.
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import os
import re
import sys
import textwrap
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
OUT = DOCS / "_generated"
TASK_PAGES = OUT / "tasks"
LEADERBOARD_PAGES = OUT / "leaderboard"
#: copied to the site's ``_static/`` (``html_static_path`` in conf.py): ``_static/media/<page>.png|mp4``
STATIC = OUT / "static"
MEDIA = STATIC / "media"
LEADERBOARD = ROOT / "leaderboard" / "reference"
#: where ``vilc-bench --profile reference --rerun-each --video`` writes: ``<profile>/<entry>.mp4``
LEADERBOARD_VIDEOS = LEADERBOARD / "videos"

#: the baseline each video shows, by the task's action kind: K_max, or the controller's hand-set gains
VIDEO_AGENTS = {"stiffness": "stiff", "force_gains": "adaptive"}
VIDEO_STEPS = (20, 40)  # at least, at most: the task's horizon in between
VIDEO_MAX_BYTES = 1_000_000

#: what the common observation entries hold (``TaskSpec.obs_layout``), and the task-specific ones
OBS_MEANING = {
    "eef_pos": "end-effector position (m, world frame)",
    "eef_vel": "end-effector velocity (m/s, world frame)",
    "f_ext": "force the environment exerts on the robot (N, world frame; a push along +x reads +x), from the "
             "wrist force/torque sensor with the weight and inertial force of the tool removed",
    "goal_pos": "the position reference (m, world frame)",
    "stiffness": "stiffness in effect on each adapted axis (N/m)",
    "force_gains": "force-controller gains in effect",
    "cube_pos": "centre of the cube (m, world frame)",
    "cube_target": "the cube's target (m, world frame)",
    "drawer_opening": "how far the drawer is open (m)",
    "object_pos": "position of the most recently dropped ball still in play (m, world frame), or zeros",
    "water_mass": "water mass held in the cup (kg)",
    "tilt": "measured tilt of the cup (rad): angle between its opening and the vertical",
    "f_desired": "desired contact force f_d (N)",
    "phase": "1 while establishing contact, 2 from the start of the sweep on",
}


# --- small helpers ----------------------------------------------------------------------------
def write_if_changed(path: Path, text: str) -> bool:
    """Write ``text`` to ``path`` unless it already holds it; returns whether it wrote."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return False
    path.write_text(text, encoding="utf-8")
    return True


_ROLE = re.compile(r":(?:py:)?[a-z]+:`~?([^`<]*?)(?:\s*<([^`>]*)>)?`")


def md_inline(text: str) -> str:
    """Docstring text (reStructuredText) as one line of Markdown for a table cell: roles become
    code, ``<``, ``>`` and ``|`` are escaped, the lines are joined."""

    def role(m: re.Match) -> str:
        if m.group(2):  # :role:`title <target>`
            return f"`{m.group(1).strip()}`"
        target = m.group(1).strip()
        return f"`{target.split('.')[-1] if '`~' in m.group(0) else target}`"

    text = _ROLE.sub(role, " ".join(str(text).split()))
    parts = re.split(r"(``[^`]*``|`[^`]*`)", text)  # leave code spans as they are, but for the pipe
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(part.replace("|", "\\|"))
        else:
            out.append(part.replace("\\", "\\\\").replace("<", "\\<").replace(">", "\\>").replace("|", "\\|")
                       .replace("*", "\\*").replace("_", "\\_"))
    return "".join(out)


def fmt_value(value: Any) -> str:
    """A default value as short Python, for a table."""
    if isinstance(value, float):
        if math.isfinite(value) and len(repr(value)) > 10:
            return f"{value:.6g}"
        return repr(value)
    if isinstance(value, tuple):
        inner = ", ".join(fmt_value(v) for v in value)
        return f"({inner},)" if len(value) == 1 else f"({inner})"
    if isinstance(value, list):
        return "[" + ", ".join(fmt_value(v) for v in value) + "]"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return f"{type(value).__name__}(...)"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def code(text: str) -> str:
    """``text`` as a Markdown code span (safe for a table cell)."""
    text = text.replace("|", "\\|")
    fence = "``" if "`" in text else "`"
    return f"{fence}{text}{fence}"


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell if cell else " " for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# --- field documentation of dataclasses --------------------------------------------------------
def _attributes_section(doc: str) -> Dict[str, str]:
    """Google-style ``Attributes:`` (or ``Args:``) entries of a docstring: name -> text; an entry
    ``a, b: text`` documents both names."""
    out: Dict[str, str] = {}
    lines = inspect.cleandoc(doc or "").splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() in ("Attributes:", "Args:", "Parameters:"):
            i += 1
            base: Optional[int] = None
            names: List[str] = []
            while i < len(lines):
                line = lines[i]
                if not line.strip():
                    i += 1
                    continue
                indent = len(line) - len(line.lstrip())
                if indent == 0:
                    break
                if base is None:
                    base = indent
                m = re.match(r"\s*([A-Za-z_][\w]*(?:\s*,\s*[A-Za-z_][\w]*)*)\s*(?:\([^)]*\))?\s*:\s*(.*)$", line)
                if indent == base and m:
                    names = [n.strip() for n in m.group(1).split(",")]
                    for n in names:
                        out[n] = m.group(2).strip()
                elif indent > base and names:
                    for n in names:
                        out[n] = (out[n] + " " + line.strip()).strip()
                else:
                    break
                i += 1
            continue
        i += 1
    return out


def _attribute_docstrings(cls: type) -> Dict[str, str]:
    """Field name -> the string literal after it, or the ``#:`` comment before it, in ``cls``'s source."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    try:
        node = ast.parse(source).body[0]
    except (SyntaxError, IndexError):
        return {}
    if not isinstance(node, ast.ClassDef):
        return {}
    lines = source.splitlines()
    out: Dict[str, str] = {}
    body = node.body
    for k, stmt in enumerate(body):
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            name = stmt.target.id
            nxt = body[k + 1] if k + 1 < len(body) else None
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                out[name] = inspect.cleandoc(nxt.value.value)
                continue
            comments = []
            j = stmt.lineno - 2
            while j >= 0 and lines[j].strip().startswith("#:"):
                comments.insert(0, lines[j].strip()[2:].strip())
                j -= 1
            if comments:
                out[name] = " ".join(comments)
    return out


def field_docs(cls: type) -> Dict[str, str]:
    """What the class and its bases say of each dataclass field: the attribute docstrings, else
    the ``Attributes:`` section of the class docstring (a subclass's text wins)."""
    out: Dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        out.update(_attributes_section(klass.__dict__.get("__doc__") or ""))
        out.update(_attribute_docstrings(klass))
    return out


def dataclass_rows(cls: type) -> List[Tuple[str, str, str]]:
    """(field, default, doc) of each field of the dataclass ``cls``."""
    docs = field_docs(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = fmt_value(f.default)
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            try:
                default = fmt_value(f.default_factory())  # type: ignore[misc]
            except Exception:  # a factory that needs more than nothing
                default = "(computed)"
        else:
            default = "required"
        rows.append((f.name, default, docs.get(f.name, "")))
    return rows


def dataclass_table(cls: type) -> str:
    rows = dataclass_rows(cls)
    if not rows:
        return "No options.\n"
    return table(["option", "default", "meaning"], [(code(n), code(d), md_inline(doc)) for n, d, doc in rows])


def first_paragraph(doc: Optional[str]) -> str:
    text = inspect.cleandoc(doc or "")
    return text.split("\n\n")[0].strip() if text else ""


def qualname(obj: Any) -> str:
    return f"{obj.__module__}.{obj.__qualname__}"


def pyref(obj: Any) -> str:
    """A cross-reference to a class, shown by its name: a link where the API reference documents it."""
    return f"{{py:class}}`~{qualname(obj)}`"


# --- tasks -------------------------------------------------------------------------------------
def page_name(task_id: str) -> str:
    """``vilc/Push-v0`` -> ``Push``, ``vilc/SweepForceTracking-HFMC-v0`` -> ``SweepForceTracking-HFMC``."""
    return re.sub(r"-v\d+$", "", task_id.split("/", 1)[-1])


def task_table() -> List[Dict[str, Any]]:
    """One dict per gymnasium id: the id, its page name, make kwargs, params class, spec and classes."""
    import vilc_tasks
    from vilc_tasks.specs.registry import gym_id_kwargs, task_classes, task_params

    ids = gym_id_kwargs()
    params = task_params()
    robosuite_classes = task_classes("robosuite")
    maniskill_classes = task_classes("maniskill")
    out = []
    for task_id in vilc_tasks.TASK_IDS:
        kwargs = dict(ids.get(task_id, {"task": page_name(task_id)}))
        name = kwargs.pop("task")
        cls = params[name]
        spec = cls.VARIANTS[kwargs["controller"]] if "controller" in kwargs and cls.VARIANTS else cls.SPEC
        controller = kwargs.get("controller") or getattr(cls, "controller", "vic")
        out.append(dict(id=task_id, page=page_name(task_id), name=name, kwargs=kwargs, params=cls, spec=spec,
                        controller=controller,
                        robosuite=robosuite_classes.get(name), maniskill=maniskill_classes.get(name)))
    return out


def _action_text(spec: Any, kwargs: Dict[str, Any], controller: str) -> str:
    import numpy as np

    n = spec.n_adapted
    lo, hi = np.asarray(spec.action_low, dtype=float), np.asarray(spec.action_high, dtype=float)
    mapping = "log-uniformly" if spec.action_map == "log" else "linearly"
    lines = [f"A `Box(-1, 1, ({n},), float32)`: one normalised value per adapted entry, mapped {mapping} onto "
             "its bounds (-1 the lower, +1 the upper).", ""]
    if spec.action_kind == "stiffness":
        axes = ", ".join(f"K_{a}" for a in spec.adapted_dofs)
        fixed = [f"K_{a} = {k:g} N/m" for a, k in zip("xyz", spec.fixed_stiffness) if a not in spec.adapted_dofs]
        lines.append(f"It sets the stiffness {axes} of the variable impedance controller, each in "
                     f"[{spec.k_min:g}, {spec.k_max:g}] N/m"
                     + (f"; the other axes stay at {', '.join(fixed)}." if fixed else "."))
        start = [f"K_{a} = {k:g}" for a, k in zip("xyz", spec.fixed_stiffness) if a in spec.adapted_dofs]
        lines.append(f"Before the first action: {', '.join(start)} N/m.")
    else:
        law = kwargs.get("controller") or controller
        gains = ", ".join(f"`{g}` in [{a:g}, {b:g}]" for g, a, b in zip(spec.adapted_dofs, lo, hi))
        lines.append(f"It sets the force controller's gains ({gains}; `action_kind == \"force_gains\"`, "
                     f"`action_map == \"{spec.action_map}\"`)" + (f", controller `{law}`." if law else "."))
        lines.append("`env.unwrapped.adaptive_law_action()` is the action of the hand-set gains.")
    lines.append("")
    lines.append(f"Episode: {spec.horizon} steps at {spec.control_freq:g} Hz "
                 f"({spec.horizon / spec.control_freq:g} s); `truncated` marks the horizon.")
    return "\n".join(lines) + "\n"


def _reward_text(spec: Any) -> str:
    w = spec.cost
    if spec.action_kind == "force_gains":
        return (f"r = -C with C = q_force (F - f_d)^2 + alpha_Q q_pos ||ds_xy||^2: F the contact force along z, "
                f"f_d the desired force, ds_xy the in-plane motion error (q_force = {w.q_force:g} 1/N^2, "
                f"q_pos = {w.q_pos:g} 1/m^2, alpha_Q = {w.alpha_Q:g}). `info[\"episode_metrics\"]` holds the force "
                "MSE (whole episode and per phase), time to steady state, overshoot, steady-state variance and "
                "motion RMS error.\n")
    return (f"r = -C with C = ds^T Q ds + K^T R K (thesis eq. 10.2 / 11.2): ds the deviation from the reference in "
            f"position (m) and velocity (m/s), K the adapted stiffness (N/m). Defaults: Q_pos = alpha_Q q_pos = "
            f"{w.alpha_Q * w.q_pos:g} 1/m^2, Q_vel = alpha_Q q_vel = {w.alpha_Q * w.q_vel:g} s^2/m^2, "
            f"R = alpha_R r = {w.alpha_R:g} x {w.r:g} 1/(N/m)^2 (`alpha_Q`, `alpha_R` are keyword arguments of "
            f"every task; `q_mode=\"linear\"` makes Q grow with the deviation). `env.unwrapped.reward_fn(obs, a, "
            "next_obs)` is the same reward as a pure, batched numpy / torch function.\n")


def _observation_table(spec: Any) -> str:
    rows = []
    for name, sl in spec.obs_layout.items():
        size = sl.stop - sl.start
        rows.append((code(name), code(f"[{sl.start}:{sl.stop}]"), str(size), md_inline(OBS_MEANING.get(name, ""))))
    return table(["entry", "slice", "size", "what it holds"], rows)


def _card_rst(cls: Optional[type]) -> str:
    """The task card (the class docstring) as reStructuredText, with ``|`` outside literals escaped:
    the cards write |x| for a norm, which reStructuredText reads as a substitution."""
    doc = inspect.cleandoc(cls.__doc__ or "") if cls is not None else ""
    if not doc:
        return ""
    parts = re.split(r"(``.*?``)", doc, flags=re.S)
    doc = "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))
    return "```{eval-rst}\n" + doc + "\n```\n"


def video_agent(spec: Any) -> str:
    return VIDEO_AGENTS.get(spec.action_kind, "stiff")


def media_paths(page: str) -> Tuple[Path, Path]:
    return MEDIA / f"{page}.png", MEDIA / f"{page}.mp4"


def task_page(t: Dict[str, Any]) -> str:
    task_id, page, name, spec, params = t["id"], t["page"], t["name"], t["spec"], t["params"]
    kwargs = t["kwargs"]
    image, video = media_paths(page)
    make_args = "".join(f", {k}={v!r}" for k, v in kwargs.items())
    lines = [f"# {page}", ""]
    ids = [f"gymnasium `{task_id}`"]
    if t["robosuite"] is not None:
        ids.append(f"robosuite `robosuite.make(\"{name}\", robots=\"Panda\"{make_args})`")
    if t["maniskill"] is not None:
        suffix = "" if not kwargs else f" with `{make_args[2:]}`"
        ids.append(f"ManiSkill3 `VILC-{name}-v1`{suffix}")
    lines += ["Made as " + "; ".join(ids) + ".", ""]
    if image.exists():
        lines += [f"![{page} after reset(seed=0)](../static/media/{page}.png)", ""]
    if video.exists():
        lines += [
            "```{raw} html",
            f'<video controls muted loop playsinline preload="metadata" width="480" '
            f'poster="../../_static/media/{page}.png" src="../../_static/media/{page}.mp4">'
            f'<a href="../../_static/media/{page}.mp4">{page}.mp4</a></video>',
            "```",
            "",
            (f"The `{video_agent(spec)}` baseline (constant K_max) from reset seed 0; the bars at the bottom show the "
             "stiffness" if spec.action_kind == "stiffness" else
             f"The `{video_agent(spec)}` baseline (the controller's adaptive law at its hand-set gains) from reset "
             "seed 0; the bars at the bottom show the gains")
            + " in effect between their bounds (blue: the lower, red: the upper). Made with "
            "`vilc_tasks.render.render_episode`.",
            "",
        ]
    lines += ["```python", "import gymnasium as gym", "import vilc_tasks  # registers the tasks", "",
              f"env = gym.make(\"{task_id}\")  # backend=\"robosuite\" by default",
              "obs, info = env.reset(seed=0)",
              "obs, reward, terminated, truncated, info = env.step(env.action_space.sample())", "```", ""]
    card = _card_rst(t["robosuite"] or t["maniskill"])
    if card:
        lines += ["## Task card", "", card]
    lines += ["## Observation", "",
              f"A float32 vector of {spec.obs_dim} entries, laid out by `env.unwrapped.obs_layout` "
              "(name -> slice):", "", _observation_table(spec)]
    lines += ["## Action", "", _action_text(spec, kwargs, t["controller"])]
    lines += ["## Reward", "", _reward_text(spec)]
    lines += ["## Parameters", "",
              f"Keyword arguments of `gym.make(\"{task_id}\", ...)` (and of the robosuite and ManiSkill classes), "
              f"the fields of `{qualname(params)}`; an unknown keyword raises `TypeError`. Every task also takes "
              "`robot=`, `alpha_Q`, `alpha_R` and robosuite's standard keyword arguments."
              + "".join(f" This id sets `{k}={v!r}`." for k, v in kwargs.items()), "",
              dataclass_table(params)]
    return "\n".join(lines)


def write_task_pages(tasks: List[Dict[str, Any]]) -> None:
    names = []
    for t in tasks:
        write_if_changed(TASK_PAGES / f"{t['page']}.md", task_page(t))
        names.append(t["page"])
    for stale in TASK_PAGES.glob("*.md"):
        if stale.stem not in names:
            stale.unlink()
    rows = []
    for t in tasks:
        spec = t["spec"]
        adapted = ", ".join(spec.adapted_dofs)
        kind = "K of " + adapted if spec.action_kind == "stiffness" else "gains " + adapted
        rows.append((f"[{t['page']}]({t['page']}.md)", code(t["id"]), md_inline(kind), str(spec.horizon)))
    index = ["# Tasks", "",
             "Every task registered with gymnasium (`vilc_tasks.TASK_IDS`), each on its own page, generated from "
             "its task card (the docstring of its robosuite class), its `TaskSpec` and its `TaskParams` dataclass.",
             "", table(["task", "gymnasium id", "action sets", "steps"], rows),
             "```{toctree}", ":hidden:", "", *names, "```", ""]
    write_if_changed(TASK_PAGES / "index.md", "\n".join(index))


# --- controllers -------------------------------------------------------------------------------
def write_controllers() -> None:
    from vilc_tasks.controllers.registry import CONTROLLERS

    rows = []
    for entry in CONTROLLERS.values():
        cfg = entry.config_class
        gains = ", ".join(getattr(cfg, "GAINS", ())) or "stiffness of the adapted axes"
        rows.append((code(entry.name), code(entry.law_type), pyref(cfg), pyref(entry.law_class),
                     code(entry.robosuite_part), md_inline(gains)))
    lines = ["The table `vilc_tasks.controllers.registry.CONTROLLERS`:", "",
             table(["name", "law type", "config", "law", "robosuite arm part", "the action sets"], rows)]
    for entry in CONTROLLERS.values():
        cfg = entry.config_class
        lines += [f"### `{entry.name}`: {md_inline(first_paragraph(cfg.__doc__))}", "",
                  f"Config `{qualname(cfg)}`; shipped defaults `vilc_tasks/controllers/configs/{entry.name}.json`.",
                  ""]
        try:  # the shipped JSON's fields and the dataclass defaults, both as the config normalises them
            shipped = entry.settings()[1]
            normalised = entry.config_class.from_dict({}).to_dict()
        except Exception:  # the JSON file is unreadable: show the dataclass defaults only
            shipped, normalised = {}, {}
        rows = []
        for name, default, doc in dataclass_rows(cfg):
            differs = name in shipped and _tuplify(shipped[name]) != _tuplify(normalised.get(name))
            value = fmt_value(_tuplify(shipped[name])) if differs else ""
            rows.append((code(name), code(default), code(value) if value else "", md_inline(doc)))
        if any(row[2] for row in rows):
            lines += [table(["field", "default", "shipped JSON (where it differs)", "meaning"], rows)]
        else:  # the shipped file holds the defaults
            lines += [table(["field", "default", "meaning"], [(n, d, doc) for n, d, _, doc in rows])]
    write_if_changed(OUT / "controllers.md", "\n".join(lines))


def _tuplify(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return tuple(_tuplify(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuplify(v) for k, v in value.items()}
    return value


# --- agents ------------------------------------------------------------------------------------
AGENT_FLAGS = ("learns", "planner", "transfers", "fine_tunes", "checkpoints", "privileged")


def _registry_functions() -> Tuple[Callable[[], Sequence[str]], Callable[[str], Any]]:
    """The registry's public lookups (names, and name -> class), wherever the package keeps them."""
    import importlib

    for module in ("vilc_tasks.agents.registry", "vilc_tasks.agents"):
        try:
            mod = importlib.import_module(module)
        except Exception:
            continue
        names = getattr(mod, "agent_names", None)
        lookup = getattr(mod, "agent_class", None)
        agents = getattr(mod, "AGENTS", None)
        if lookup is None and agents is not None:
            lookup = agents.__getitem__
        if names is None and agents is not None:
            names = lambda agents=agents: tuple(sorted(agents))  # noqa: E731
        if names is not None and lookup is not None:
            return names, lookup
    raise ImportError("no agent registry with agent_names / agent_class (or AGENTS) found")


def write_agents() -> None:
    lines: List[str] = []
    try:
        names_fn, lookup = _registry_functions()
        names = list(names_fn())
    except Exception as exc:  # the registry is unavailable: say so on the page instead of failing the build
        write_if_changed(OUT / "agents.md", f"The agent registry could not be read here ({type(exc).__name__}: "
                                            f"{md_inline(str(exc))}).\n")
        return
    classes: Dict[str, Any] = {}
    broken: Dict[str, str] = {}
    for name in names:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                classes[name] = lookup(name)
        except Exception as exc:
            broken[name] = f"{type(exc).__name__}: {exc}"
    rows = []
    for name, cls in classes.items():
        flags = [f for f in AGENT_FLAGS if getattr(cls, f, False) is True]
        units = ", ".join(getattr(cls, "budget_units", ()) or ())
        rows.append((f"[`{name}`](#agent-{_slug(name)})", pyref(cls), md_inline(first_paragraph(cls.__doc__)),
                     md_inline(", ".join(flags)), md_inline(units)))
    lines += ["The registered agents (`vilc_tasks.agents.registry.agent_names()`, each looked up with "
              "`agent_class(name)`): the entry point's name, the class, what it declares "
              "(`learns`, `planner`, `transfers`, `fine_tunes`, `checkpoints`, `privileged`) and the units its "
              "training budget may count.", "",
              table(["name", "class", "what it is", "declares", "budget units"], rows)]
    for name, reason in broken.items():
        lines += [f"- `{name}` is registered but could not be loaded: {md_inline(reason)}", ""]
    for name, cls in classes.items():
        config = getattr(cls, "Config", None)
        lines += [f"({_slug('agent-' + name)})=", f"### `{name}`", "", f"{{py:class}}`{qualname(cls)}`.", ""]
        doc = first_paragraph(cls.__doc__)
        if doc:
            lines += [md_inline(doc), ""]
        module_doc = first_paragraph(getattr(sys.modules.get(cls.__module__), "__doc__", None))
        if module_doc:
            lines += [f"From its module, {{py:mod}}`{cls.__module__}`: {md_inline(module_doc)}", ""]
        if config is not None and dataclasses.is_dataclass(config):
            lines += [f"Options (`make_agent(\"{name}\", ...)`), the fields of `{qualname(config)}`:", "",
                      dataclass_table(config)]
        else:
            lines += ["No options.", ""]
    write_if_changed(OUT / "agents.md", "\n".join(lines))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


# --- leaderboard ------------------------------------------------------------------------------
def leaderboard_folders() -> List[Path]:
    """The experiment folders of the reference leaderboard that hold a ``leaderboard.md``."""
    if not LEADERBOARD.is_dir():
        return []
    return sorted((p for p in LEADERBOARD.iterdir() if (p / "leaderboard.md").is_file()),
                  key=lambda p: [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)])


def _video_key(video: Path) -> Tuple[str, str, int]:
    """(task slug, agent label, seed) of a video named ``<label>-<task slug>-seed<seed>.mp4``."""
    stem, _, seed = video.stem.rpartition("-seed")
    label, _, task = stem.partition("-vilc_")
    return f"vilc_{task}", label, int(seed) if seed.isdigit() else -1


def leaderboard_videos(profile: str) -> List[str]:
    """The section of an experiment's page that shows the MP4s ``vilc-bench --video
    leaderboard/reference/videos`` wrote for it (each copied to the site's ``_static/``): per
    task, one per agent (its lowest seed with a video); empty if there is none."""
    chosen: Dict[Tuple[str, str], Path] = {}
    for video in sorted((LEADERBOARD_VIDEOS / profile).glob("*.mp4"), key=_video_key):
        task, label, _ = _video_key(video)
        chosen.setdefault((task, label), video)
    if not chosen:
        return []
    target = STATIC / "leaderboard" / profile
    target.mkdir(parents=True, exist_ok=True)
    lines = ["## Videos", "",
             "The first evaluation episode of entries run with `--video` (those of the Reruns table and the "
             "entries run since with videos), one per agent and task (its lowest seed with a video), each "
             "replayed with the agent as that run trained it (the bars show the stiffness or gains it "
             "commands).", ""]
    task = None
    for (video_task, _), video in chosen.items():
        if video_task != task:
            task = video_task
            lines += [f"### {task.replace('_', '/', 1)}", ""]
        data = video.read_bytes()
        if not (target / video.name).exists() or (target / video.name).read_bytes() != data:
            (target / video.name).write_bytes(data)
        src = f"../../_static/leaderboard/{profile}/{video.name}"
        lines += [f"**{video.stem}**", "", "```{raw} html",
                  f'<video controls muted loop playsinline preload="metadata" width="480" src="{src}">'
                  f'<a href="{src}">{video.name}</a></video>', "```", ""]
    return lines


def write_leaderboard_pages() -> None:
    names = []
    for folder in leaderboard_folders():
        rel = os.path.relpath(folder / "leaderboard.md", LEADERBOARD_PAGES)
        text = "\n".join(["```{include} " + rel, ":relative-images:", "```", ""] + leaderboard_videos(folder.name))
        write_if_changed(LEADERBOARD_PAGES / f"{folder.name}.md", text)
        names.append(folder.name)
    for stale in LEADERBOARD_PAGES.glob("*.md"):
        if stale.stem not in names:
            stale.unlink()
    # the toctree docs/leaderboard.md includes: the experiments in their order (ch9 before ch10)
    toc = ["```{toctree}", ":maxdepth: 1", "", *(f"_generated/leaderboard/{name}" for name in names), "```", ""]
    if not names:
        toc = ["No experiment folder with a `leaderboard.md` under `leaderboard/reference/` yet.", ""]
    write_if_changed(OUT / "leaderboard_toc.md", "\n".join(toc))


# --- media -------------------------------------------------------------------------------------
def render_media(tasks: List[Dict[str, Any]], force: bool = False, log: Callable[[str], None] = print) -> List[str]:
    """The image and video of every task page, where missing (all of them with ``force``); returns
    the pages whose media failed (each failure is logged, the other pages still rendered)."""
    todo = [t for t in tasks if force or not all(p.exists() for p in media_paths(t["page"]))]
    failed: List[str] = []
    for t in todo:
        try:
            _render_task(t, log)
        except Exception as exc:
            failed.append(t["page"])
            log(f"could not render {t['page']}: {type(exc).__name__}: {exc}")
    return failed


def _render_task(t: Dict[str, Any], log: Callable[[str], None]) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym
    import numpy as np
    from PIL import Image

    from vilc_tasks.agents import applicable, make_agent
    from vilc_tasks.render import render_episode

    MEDIA.mkdir(parents=True, exist_ok=True)
    start = time.time()
    image, video = media_paths(t["page"])
    agent = video_agent(t["spec"])
    env = gym.make(t["id"], render_mode="rgb_array")
    try:
        if not applicable(agent, env):
            raise ValueError(f"the video's agent {agent!r} cannot run on {t['id']}")
        env.reset(seed=0)
        frame = np.asarray(env.render(), dtype=np.uint8)
        steps = int(min(max(t["spec"].horizon, VIDEO_STEPS[0]), VIDEO_STEPS[1]))
        tmp_video = video.with_name(video.stem + ".tmp.mp4")
        render_episode(env, make_agent(agent), tmp_video, seed=0, max_steps=steps)
        if tmp_video.stat().st_size > VIDEO_MAX_BYTES:  # keep every video under 1 MB: every other frame
            render_episode(env, make_agent(agent), tmp_video, seed=0, max_steps=steps, every=2)
        tmp_image = image.with_name(image.stem + ".tmp.png")
        Image.fromarray(frame).save(tmp_image)
        tmp_image.replace(image)
        tmp_video.replace(video)
    finally:
        env.close()
    log(f"rendered {t['page']}: {image.name}, {video.name} ({video.stat().st_size / 1e3:.0f} kB, {agent}) "
        f"in {time.time() - start:.1f} s")


# --- entry points -----------------------------------------------------------------------------
def write_pages() -> List[Dict[str, Any]]:
    """Every generated page (no simulation); returns the task table."""
    OUT.mkdir(parents=True, exist_ok=True)
    MEDIA.mkdir(parents=True, exist_ok=True)
    tasks = task_table()
    write_task_pages(tasks)
    write_controllers()
    write_agents()
    write_leaderboard_pages()
    return tasks


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pages", action="store_true", help="the pages only, no image or video")
    parser.add_argument("--force", action="store_true", help="render every image and video again")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    tasks = write_pages()
    if not args.pages:
        failed = render_media(tasks, force=args.force)
        write_task_pages(tasks)  # the pages now show the media
        if failed:
            print(f"no image or video for {', '.join(failed)}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
