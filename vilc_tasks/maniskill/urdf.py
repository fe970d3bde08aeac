"""URDF variants of ManiSkill's Panda (``panda_v2.urdf``) carrying this project's end-effectors.

:func:`panda_urdf` returns the path of a URDF for one of :data:`TOOLS`:

``"fingers"``
    ManiSkill's own ``robots/panda/panda_v2.urdf``, unchanged (9 active joints).
``"cup"``
    The fingers, their pads and the two prismatic finger joints removed (7 active joints);
    a rigid link ``vilc_cup`` fixed to ``panda_hand``: the cup on an L-bracket of robosuite's
    ``CupGripper`` (``vilc_tasks/assets/grippers/cup_gripper.xml``).
``"sweep_tip"``
    Fingers removed likewise; a rigid link ``vilc_sweep_tip`` fixed to ``panda_hand``: the rod
    with a 15 mm radius sphere of robosuite's ``SweepTipGripper`` (``sweep_tip.xml``).

The tool geometry, mass, inertia and TCP are read from the robosuite MJCF files at generation
time, so both simulators share one definition. Lengths are in metres, masses in kg, inertias in
kg m^2.

Frame correspondence
--------------------
robosuite mounts a gripper on the Panda body ``right_hand``: ``link7`` translated 0.1065 m along
its z axis and rotated -45 deg about z (quat ``0.924 0 0 -0.383``); the gripper XML's root body has
identity pose there. ManiSkill's ``panda_hand`` is ``link7`` translated 0.107 m along z
(``panda_link8``) and rotated -45 deg about z (``panda_hand_joint``). Both models share Franka's
link7 frame, so the two frames have identical axes and lie 0.5 mm apart along the approach
axis. We take the robosuite gripper frame to BE ``panda_hand`` (the 0.5 mm is ignored): every
position in the MJCF is used unchanged in the ``panda_hand`` frame. Hence, in ``panda_hand``:

* z is the approach axis (out of the flange; world -z when the hand points straight down, as
  in ManiSkill's ``rest`` keyframe, where also hand x = world +x, away from the base);
* cup: the floor (0.13 x 0.13 x 0.012 box) is centred at (0.2, 0, 0.03), walls rise towards -z,
  so the opening faces up when the hand points down; ``panda_hand_tcp`` is moved to the centre
  of the floor's inner face, (0.2, 0, 0.024), where robosuite's ``grip_site`` is;
* sweep tip: rod (visual only) along z, sphere (r 0.015, the only collision shape) centred at
  (0, 0, 0.12); ``panda_hand_tcp`` is moved to the sphere centre, (0, 0, 0.12).

``panda_hand_tcp`` keeps the orientation of ``panda_hand`` (as ``grip_site`` keeps the gripper
frame's). MJCF geoms of ``group="1"`` become URDF visuals only (the cup's bracket, the rod),
``group="0"`` geoms become collisions (plus a visual unless a group-1 twin exists). URDF cannot
carry friction: set it through ManiSkill's ``urdf_config`` for the tool link (the XML uses 0.8
for the cup floor).

Generated files (URDF plus a sibling SRDF, which SAPIEN's loader picks up automatically and
which keeps ManiSkill's self-collision filter minus the finger entries, plus tool/hand and
tool/link7) go to ``$VILC_CACHE_DIR`` or ``~/.cache/vilc_tasks/urdf``, named
``panda_<tool>_<hash>.urdf`` with a hash of their content. They are written atomically and only
when missing, so parallel processes can call :func:`panda_urdf` safely. Mesh ``filename``
attributes are rewritten to absolute paths under ManiSkill's panda asset directory.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

TOOLS: tuple[str, ...] = ("fingers", "cup", "sweep_tip")
"""Valid values of ``tool`` for :func:`panda_urdf`."""

TOOL_LINK: dict[str, str] = {"cup": "vilc_cup", "sweep_tip": "vilc_sweep_tip"}
"""Name of the rigid tool link in each generated URDF."""

TCP_LINK = "panda_hand_tcp"
HAND_LINK = "panda_hand"

_GRIPPER_XML = {"cup": "cup_gripper.xml", "sweep_tip": "sweep_tip.xml"}
_GRIPPER_DIR = Path(__file__).resolve().parent.parent / "assets" / "grippers"
_FINGER_ROOTS = ("panda_leftfinger", "panda_rightfinger")


def _panda_dir() -> Path:
    from mani_skill import PACKAGE_ASSET_DIR

    return Path(PACKAGE_ASSET_DIR) / "robots" / "panda"


def _cache_dir() -> Path:
    env = os.environ.get("VILC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "vilc_tasks" / "urdf"


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _floats(text: str | None, n: int) -> list[float]:
    """MJCF number list, or ``n`` zeros when the attribute is absent."""
    return [float(v) for v in text.split()] if text else [0.0] * n


def _check_identity(elem: ET.Element) -> None:
    """Raise if an MJCF element carries a rotation (the converter handles translations only)."""
    quat = elem.get("quat")
    if quat is not None and _floats(quat, 4) != [1.0, 0.0, 0.0, 0.0]:
        raise NotImplementedError(f"rotated MJCF element {elem.get('name')!r} is not supported")
    for key in ("euler", "axisangle", "xyaxes", "zaxis", "fromto"):
        if elem.get(key) is not None:
            raise NotImplementedError(f"MJCF attribute {key!r} on {elem.get('name')!r} is not supported")


def _geometry(geom: ET.Element) -> ET.Element:
    """URDF ``<geometry>`` for an MJCF box (half sizes), sphere or cylinder (radius, half length)."""
    kind = geom.get("type", "sphere")
    size = _floats(geom.get("size"), 3)
    g = ET.Element("geometry")
    if kind == "box":
        ET.SubElement(g, "box", size=_fmt(2 * s for s in size[:3]))
    elif kind == "sphere":
        ET.SubElement(g, "sphere", radius=_fmt(size[:1]))
    elif kind == "cylinder":
        ET.SubElement(g, "cylinder", radius=_fmt(size[:1]), length=_fmt([2 * size[1]]))
    else:
        raise NotImplementedError(f"MJCF geom type {kind!r} is not supported")
    return g


def _tool_link(tool: str) -> tuple[ET.Element, list[float]]:
    """Build the URDF ``<link>`` for ``tool`` from its MJCF; return it and the TCP position (m)
    in the gripper (= ``panda_hand``) frame."""
    root = ET.parse(_GRIPPER_DIR / _GRIPPER_XML[tool]).getroot()
    body = root.find("worldbody/body")
    if body is None:
        raise ValueError(f"no body in {_GRIPPER_XML[tool]}")
    _check_identity(body)
    if any(abs(v) > 0 for v in _floats(body.get("pos"), 3)):
        raise NotImplementedError("the gripper root body must sit at the mount frame")
    link = ET.Element("link", name=TOOL_LINK[tool])

    inertial = body.find("inertial")
    if inertial is None:
        raise ValueError(f"no inertial in {_GRIPPER_XML[tool]}")
    _check_identity(inertial)
    diag = _floats(inertial.get("diaginertia"), 3)
    inert = ET.SubElement(link, "inertial")
    ET.SubElement(inert, "origin", xyz=_fmt(_floats(inertial.get("pos"), 3)), rpy="0 0 0")
    ET.SubElement(inert, "mass", value=_fmt([float(inertial.get("mass"))]))
    ET.SubElement(inert, "inertia", ixx=_fmt(diag[:1]), iyy=_fmt(diag[1:2]), izz=_fmt(diag[2:3]),
                  ixy="0", ixz="0", iyz="0")

    geoms = body.findall("geom")

    def key(g: ET.Element) -> tuple:
        return (g.get("type", "sphere"), tuple(_floats(g.get("pos"), 3)), tuple(_floats(g.get("size"), 3)))
    visual_keys = {key(g) for g in geoms if g.get("group", "0") == "1"}
    for geom in geoms:
        _check_identity(geom)
        group = geom.get("group", "0")
        origin = dict(xyz=_fmt(_floats(geom.get("pos"), 3)), rpy="0 0 0")
        name = geom.get("name", "")
        if group == "1" or key(geom) not in visual_keys:
            vis = ET.SubElement(link, "visual", name=name)
            ET.SubElement(vis, "origin", **origin)
            vis.append(_geometry(geom))
            rgba = geom.get("rgba")
            if rgba:
                mat = ET.SubElement(vis, "material", name=f"vilc_{name}")
                ET.SubElement(mat, "color", rgba=rgba)
        if group == "0":
            col = ET.SubElement(link, "collision", name=name)
            ET.SubElement(col, "origin", **origin)
            col.append(_geometry(geom))

    eef = body.find("body[@name='eef']")
    site = eef.find("site[@name='grip_site']") if eef is not None else None
    if eef is None or site is None:
        raise ValueError(f"no eef/grip_site in {_GRIPPER_XML[tool]}")
    _check_identity(eef)
    _check_identity(site)
    tcp = [a + b for a, b in zip(_floats(eef.get("pos"), 3), _floats(site.get("pos"), 3))]
    return link, tcp


def _removed_links(robot: ET.Element) -> set[str]:
    """The finger links and everything attached below them (the pads)."""
    removed = set(_FINGER_ROOTS)
    changed = True
    while changed:
        changed = False
        for joint in robot.findall("joint"):
            parent, child = joint.find("parent").get("link"), joint.find("child").get("link")
            if parent in removed and child not in removed:
                removed.add(child)
                changed = True
    return removed


def _build_urdf(tool: str) -> tuple[str, str]:
    """Return (URDF text, SRDF text) for a tool variant."""
    panda = _panda_dir()
    robot = ET.parse(panda / "panda_v2.urdf").getroot()
    removed = _removed_links(robot)
    for elem in list(robot):
        if elem.tag == "link" and elem.get("name") in removed:
            robot.remove(elem)
        elif elem.tag == "joint" and (elem.find("child").get("link") in removed
                                      or elem.find("parent").get("link") in removed):
            robot.remove(elem)
    for elem in robot.iter():
        fname = elem.get("filename")
        if fname and not fname.startswith("package://") and not os.path.isabs(fname):
            elem.set("filename", str((panda / fname).resolve()))

    link, tcp = _tool_link(tool)
    robot.append(link)
    joint = ET.SubElement(robot, "joint", name=f"{TOOL_LINK[tool]}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=HAND_LINK)
    ET.SubElement(joint, "child", link=TOOL_LINK[tool])
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    tcp_joint = robot.find(f"joint[@name='{TCP_LINK}_joint']")
    if tcp_joint is None or tcp_joint.find("origin") is None:
        raise ValueError("panda_v2.urdf has no panda_hand_tcp_joint origin")
    tcp_joint.find("origin").set("xyz", _fmt(tcp))
    tcp_joint.find("origin").set("rpy", "0 0 0")
    robot.set("name", f"panda_{tool}")

    srdf = ET.parse(panda / "panda_v2.srdf").getroot()
    for parent in list(srdf.iter()):
        for child in list(parent):
            names = {child.get("name"), child.get("link1"), child.get("link2")}
            if child.tag in ("link", "disable_collisions") and names & removed:
                parent.remove(child)
    for other, reason in ((HAND_LINK, "Adjacent"), ("panda_link7", "Default")):
        ET.SubElement(srdf, "disable_collisions", link1=TOOL_LINK[tool], link2=other, reason=reason)
    hand_group = srdf.find("group[@name='hand']")
    if hand_group is not None:
        ET.SubElement(hand_group, "link", name=TOOL_LINK[tool])

    texts = []
    for tree in (robot, srdf):
        ET.indent(tree, space="  ")
        texts.append('<?xml version="1.0" ?>\n' + ET.tostring(tree, encoding="unicode") + "\n")
    return texts[0], texts[1]


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def panda_urdf(tool: str) -> str:
    """Path of a URDF of ManiSkill's Panda with end-effector ``tool``.

    Args:
        tool: one of :data:`TOOLS`: ``"fingers"`` (ManiSkill's ``panda_v2.urdf`` itself),
            ``"cup"`` (link ``vilc_cup``, TCP at the cup floor centre, (0.2, 0, 0.024) m in
            ``panda_hand``) or ``"sweep_tip"`` (link ``vilc_sweep_tip``, TCP at the sphere centre,
            (0, 0, 0.12) m in ``panda_hand``). See the module docstring for conventions.

    Returns:
        Absolute path (str) of the URDF. Generated variants live in the cache directory
        (``$VILC_CACHE_DIR`` or ``~/.cache/vilc_tasks/urdf``) next to their SRDF; a file that
        already exists is returned as is.

    Raises:
        ValueError: if ``tool`` is not one of :data:`TOOLS`.
    """
    if tool not in TOOLS:
        raise ValueError(f"unknown tool {tool!r}; valid choices are {TOOLS}")
    if tool == "fingers":
        return str(_panda_dir() / "panda_v2.urdf")
    urdf, srdf = _build_urdf(tool)
    digest = hashlib.sha256((urdf + "\0" + srdf).encode()).hexdigest()[:12]
    cache = _cache_dir()
    path = cache / f"panda_{tool}_{digest}.urdf"
    srdf_path = path.with_suffix(".srdf")
    if path.is_file() and srdf_path.is_file():
        return str(path)
    cache.mkdir(parents=True, exist_ok=True)
    # SRDF first: once the URDF is visible its SRDF is too.
    if not srdf_path.is_file():
        _write_atomic(srdf_path, srdf)
    if not path.is_file():
        _write_atomic(path, urdf)
    return str(path)
