"""The Panda URDF variants load in SAPIEN with the tool geometry, mass and TCP of the robosuite XMLs."""
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import sapien

from vilc_tasks.maniskill.urdf import TOOL_LINK, TOOLS, panda_urdf

GRIPPERS = Path(__file__).resolve().parents[2] / "vilc_tasks" / "assets" / "grippers"
REST = np.array([0.0, np.pi / 8, 0.0, -5 * np.pi / 8, 0.0, 3 * np.pi / 4, np.pi / 4])
HAND_SUBTREE = ("panda_hand", "panda_hand_tcp", "panda_leftfinger", "panda_rightfinger",
                "panda_leftfinger_pad", "panda_rightfinger_pad", "vilc_cup", "vilc_sweep_tip")


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VILC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def xml_geom(fname, name):
    """(pos, size) of a geom of a robosuite gripper XML, read independently of the module."""
    geom = ET.parse(GRIPPERS / fname).getroot().find(f".//geom[@name='{name}']")
    return np.array(geom.get("pos").split(), float), np.array(geom.get("size").split(), float)


def xml_mass(fname):
    return float(ET.parse(GRIPPERS / fname).getroot().find(".//inertial").get("mass"))


def load(path, timestep=1 / 500):
    scene = sapien.Scene()
    scene.set_timestep(timestep)
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(path)
    assert robot is not None
    robot.set_qpos(np.zeros(robot.dof))  # link poses are computed on set_qpos / step only
    # keep the scene referenced by the caller: its links die with it
    return scene, robot, {link.name: link for link in robot.get_links()}


def rel_pose(links, a, b):
    """Pose of link b in the frame of link a."""
    return links[a].entity_pose.inv() * links[b].entity_pose


def hold(robot, qpos):
    robot.set_qpos(qpos)
    for joint, q in zip(robot.get_active_joints(), qpos):
        joint.set_drive_properties(1e5, 1e3)
        joint.set_drive_target(q)


def test_unknown_tool_error():
    with pytest.raises(ValueError) as err:
        panda_urdf("gripper")
    for name in ("fingers", "cup", "sweep_tip"):
        assert name in str(err.value)
    assert TOOLS == ("fingers", "cup", "sweep_tip")


def test_fingers_is_maniskill_urdf():
    from mani_skill import PACKAGE_ASSET_DIR

    path = panda_urdf("fingers")
    assert Path(path) == Path(PACKAGE_ASSET_DIR) / "robots" / "panda" / "panda_v2.urdf"
    scene, robot, links = load(path)
    assert len(robot.get_active_joints()) == 9
    assert "panda_leftfinger" in links and "panda_hand_tcp" in links


@pytest.mark.parametrize("tool", ["cup", "sweep_tip"])
def test_cached_once_and_portable(tool, cache):
    path = Path(panda_urdf(tool))
    assert path.parent == cache and path.name.startswith(f"panda_{tool}_") and path.suffix == ".urdf"
    assert path.with_suffix(".srdf").is_file()
    mtime = path.stat().st_mtime_ns
    assert panda_urdf(tool) == str(path)
    assert path.stat().st_mtime_ns == mtime
    assert not [p for p in cache.iterdir() if p.name.endswith(".tmp")]
    root = ET.parse(path).getroot()
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(Path(f).is_absolute() and Path(f).is_file() for f in meshes)
    names = {e.get("name") for e in root if e.tag in ("link", "joint")}
    assert not {n for n in names if "finger" in n}
    assert TOOL_LINK[tool] in names


@pytest.mark.parametrize("tool,fname", [("cup", "cup_gripper.xml"), ("sweep_tip", "sweep_tip.xml")])
def test_tool_links_and_mass(tool, fname):
    fscene, _, flinks = load(panda_urdf("fingers"))
    scene, robot, links = load(panda_urdf(tool))
    assert len(robot.get_active_joints()) == 7
    assert {"panda_hand", "panda_hand_tcp", TOOL_LINK[tool]} <= set(links)
    assert not [n for n in links if "finger" in n]
    tool_mass = xml_mass(fname)
    assert links[TOOL_LINK[tool]].mass == pytest.approx(tool_mass, rel=1e-3)
    finger_mass = sum(link.mass for name, link in flinks.items() if "finger" in name)
    bare_hand = sum(flinks[n].mass for n in HAND_SUBTREE if n in flinks) - finger_mass
    hand = sum(links[n].mass for n in HAND_SUBTREE if n in links)
    assert hand - bare_hand == pytest.approx(tool_mass, rel=0.01)
    arm = sum(link.mass for name, link in links.items() if name not in HAND_SUBTREE)
    farm = sum(link.mass for name, link in flinks.items() if name not in HAND_SUBTREE)
    assert arm == pytest.approx(farm, rel=1e-6)


def test_sweep_tip_tcp_and_sphere():
    tip_pos, tip_size = xml_geom("sweep_tip.xml", "tip")
    scene, robot, links = load(panda_urdf("sweep_tip"))
    tcp = rel_pose(links, "panda_hand", "panda_hand_tcp")
    np.testing.assert_allclose(tcp.p, tip_pos, atol=1e-6)
    assert tip_pos[2] == pytest.approx(0.12)
    np.testing.assert_allclose(np.abs(tcp.q), [1, 0, 0, 0], atol=1e-6)
    shapes = links["vilc_sweep_tip"].get_collision_shapes()
    assert len(shapes) == 1 and isinstance(shapes[0], sapien.physx.PhysxCollisionShapeSphere)
    assert shapes[0].radius == pytest.approx(tip_size[0])
    np.testing.assert_allclose(shapes[0].local_pose.p, tip_pos, atol=1e-6)
    # at the rest keyframe the approach axis points down: the tip is 0.12 m below the flange
    robot.set_qpos(REST)
    hand, tip = links["panda_hand"].entity_pose.p, links["panda_hand_tcp"].entity_pose.p
    np.testing.assert_allclose(tip - hand, [0, 0, -tip_pos[2]], atol=1e-4)


def test_cup_tcp_at_floor_centre():
    floor_pos, floor_half = xml_geom("cup_gripper.xml", "cup_bottom")
    expected = floor_pos - [0, 0, floor_half[2]]  # inner face: the walls rise towards -z
    assert np.linalg.norm(expected[:2]) == pytest.approx(0.2)
    scene, _, links = load(panda_urdf("cup"))
    tcp = rel_pose(links, "panda_hand", "panda_hand_tcp")
    np.testing.assert_allclose(tcp.p, expected, atol=1e-6)
    np.testing.assert_allclose(np.abs(tcp.q), [1, 0, 0, 0], atol=1e-6)
    shapes = links["vilc_cup"].get_collision_shapes()
    assert len(shapes) == 5 and all(isinstance(s, sapien.physx.PhysxCollisionShapeBox) for s in shapes)
    floor = min(shapes, key=lambda s: np.linalg.norm(s.local_pose.p - floor_pos))
    np.testing.assert_allclose(floor.half_size, floor_half, atol=1e-6)


def test_cup_horizontal_and_holds_a_ball():
    scene, robot, links = load(panda_urdf("cup"))
    scene.add_ground(0.0)
    hold(robot, REST)
    cup = links["vilc_cup"].entity_pose
    floor_normal = -cup.to_transformation_matrix()[:3, 2]  # the cup opens towards -z of the hand
    assert math.degrees(math.acos(np.clip(floor_normal[2], -1, 1))) < 1.0
    tcp = links["panda_hand_tcp"].entity_pose.p.copy()
    hand = links["panda_hand"].entity_pose.p
    assert np.linalg.norm((tcp - hand)[:2]) == pytest.approx(0.2, abs=1e-3)  # beside the flange
    assert tcp[2] > 0.1

    radius = 0.005
    builder = scene.create_actor_builder()
    builder.add_sphere_collision(radius=radius)
    ball = builder.build(name="ball")
    ball.set_pose(sapien.Pose(tcp + [0.02, -0.015, 0.1]))
    for _ in range(500):  # 1 s
        robot.set_qf(robot.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))
        scene.step()
    np.testing.assert_allclose(robot.get_qpos(), REST, atol=1e-3)
    p = ball.pose.p
    assert p[2] == pytest.approx(tcp[2] + radius, abs=2e-3)  # resting on the floor
    inner_half = 0.065 - 0.006  # inner half width of the cup (wall centre minus half thickness)
    assert np.all(np.abs(p[:2] - tcp[:2]) < inner_half)
    body = ball.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
    assert np.linalg.norm(body.linear_velocity) < 1e-2
