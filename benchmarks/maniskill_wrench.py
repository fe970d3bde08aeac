"""The two ways to sense the hand's external force on SAPIEN, compared: cost and accuracy.

SAPIEN has no force/torque sensor. Our ManiSkill controller estimates f_ext from the
**incoming joint force** of ``panda_hand`` (the wrench its parent exerts on the hand subtree,
Newton-Euler on the subtree; :class:`vilc_tasks.maniskill.controllers.SapienArmState`). The
alternative is to **sum the contact impulses** on the hand subtree's links over a physics step.
Scene: the Panda with the cup (``vilc_panda_cup``), K = 2000 N/m, a 0.3 kg box resting on the
cup floor, the cup level and then tilted by ``--tilt`` degrees (the box is then held partly by
friction). The true external force is the box's weight, (0, 0, -m g). Printed: each estimate's
error (N) at rest for both poses, and the cost of one estimate (microseconds), in one process.

    .venv/bin/python benchmarks/maniskill_wrench.py [--tilt 20]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import sapien

from vilc_tasks.core import level_orientation
from vilc_tasks.maniskill.base import ManiSkillTask
from vilc_tasks.maniskill.robots import PandaCup
from vilc_tasks.specs.tasks import FALLING_OBJECT

BOX_MASS, BOX_HALF = 0.3, 0.02  # kg, m


class BoxInCup(ManiSkillTask):
    SPEC = FALLING_OBJECT
    AGENT = PandaCup

    def _load_objects(self, options: dict) -> None:
        b = self.scene.create_actor_builder()
        b.add_box_collision(half_size=[BOX_HALF] * 3, density=BOX_MASS / (2 * BOX_HALF) ** 3,
                            material=sapien.pysapien.physx.PhysxMaterial(1.0, 1.0, 0.0))
        b.initial_pose = sapien.Pose(p=[0.5, 0.5, 0.05])
        self.box = b.build(name="box")

    def _episode_start(self) -> None:
        p = self.core.arm.state.pos
        self.box.set_pose(sapien.Pose(p=[p[0], p[1], p[2] + BOX_HALF + 0.002]))


def contact_force(env: BoxInCup) -> np.ndarray:
    """Env-on-robot force (N, world): contact impulses on the hand subtree's links over one step."""
    links = {link.entity.name for link in env.core.arm.state.subtree}
    f = np.zeros(3)
    for c in env.scene.px.get_contacts():
        b0, b1 = c.bodies[0].entity.name, c.bodies[1].entity.name
        if (b0 in links) == (b1 in links):
            continue
        sign = 1.0 if b0 in links else -1.0  # impulses act on body 0
        for pt in c.points:
            f += sign * np.asarray(pt.impulse, dtype=float)
    return f / env.scene.px.timestep


def settle(env: BoxInCup, steps: int) -> None:
    for _ in range(steps):
        env.vilc_step(np.array([1.0]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tilt", type=float, default=20.0, help="cup tilt about the world x axis (deg)")
    p.add_argument("--calls", type=int, default=2000, help="estimates timed per method")
    args = p.parse_args()
    env = BoxInCup(obs_mode="none")
    env.vilc_reset(0)
    truth = np.array([0.0, 0.0, -BOX_MASS * 9.81])
    st = env.core.arm.state
    print(f"box {BOX_MASS} kg: true f_ext = {truth.round(3)} N")
    for label, tilt in (("level", 0.0), (f"tilted {args.tilt:g} deg", args.tilt)):
        a = np.radians(tilt)
        Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        env.core.arm.set_reference(st.pos, Rx @ level_orientation(st.rot))
        settle(env, 20)
        joint, contact = st.last_wrench[:3], contact_force(env)
        print(f"{label:>16}: incoming joint force {joint.round(3)} (error {np.linalg.norm(joint - truth):.3f} N); "
              f"contact sum {contact.round(3)} (error {np.linalg.norm(contact - truth):.3f} N)")
    for name, fn in (("incoming joint force", st.external_wrench), ("contact sum", lambda: contact_force(env))):
        fn()
        t = time.perf_counter()
        for _ in range(args.calls):
            fn()
        print(f"{name:>22}: {(time.perf_counter() - t) / args.calls * 1e6:.1f} us per estimate")
    env.close()


if __name__ == "__main__":
    main()
