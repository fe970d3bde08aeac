<mujoco model="drawer">
    <!-- A cabinet with one drawer sliding along -x (towards the robot) and a U-shaped handle whose
         bar stands 4 cm proud of the drawer front, so closed fingers can pull it without a grasp.
         Damping and dry friction of the slide set how much force opening takes. -->
    <worldbody>
        <body>
            <body name="object" pos="0 0 0">
                <geom name="cabinet_top" type="box" pos="0 0 0.16" size="0.15 0.16 0.01" rgba="0.55 0.4 0.3 1" group="0"/>
                <geom name="cabinet_bottom" type="box" pos="0 0 0.01" size="0.15 0.16 0.01" rgba="0.55 0.4 0.3 1" group="0"/>
                <geom name="cabinet_left" type="box" pos="0 0.15 0.085" size="0.15 0.01 0.065" rgba="0.55 0.4 0.3 1" group="0"/>
                <geom name="cabinet_right" type="box" pos="0 -0.15 0.085" size="0.15 0.01 0.065" rgba="0.55 0.4 0.3 1" group="0"/>
                <geom name="cabinet_back" type="box" pos="0.14 0 0.085" size="0.01 0.14 0.065" rgba="0.55 0.4 0.3 1" group="0"/>
                <body name="slider" pos="0 0 0.08">
                    <joint name="slide" type="slide" axis="-1 0 0" range="0 0.25" damping="10" frictionloss="8" armature="0.5"/>
                    <inertial pos="0 0 0" mass="2.0" diaginertia="0.02 0.02 0.02"/>
                    <geom name="front" type="box" pos="-0.15 0 0" size="0.01 0.135 0.055" rgba="0.75 0.6 0.45 1" group="0" contype="1" conaffinity="1"/>
                    <geom name="floor" type="box" pos="0 0 -0.05" size="0.14 0.13 0.005" rgba="0.75 0.6 0.45 1" group="0" contype="0" conaffinity="0"/>
                    <geom name="handle_bar" type="capsule" fromto="-0.2 -0.06 0.02 -0.2 0.06 0.02" size="0.008" rgba="0.2 0.2 0.2 1" group="0" friction="0.3 0.005 0.0001"/>
                    <geom name="handle_post_l" type="box" pos="-0.18 0.06 0.02" size="0.02 0.006 0.006" rgba="0.2 0.2 0.2 1" group="0"/>
                    <geom name="handle_post_r" type="box" pos="-0.18 -0.06 0.02" size="0.02 0.006 0.006" rgba="0.2 0.2 0.2 1" group="0"/>
                    <site name="handle_site" pos="-0.2 0 0.02" size="0.005" rgba="1 0 0 0"/>
                </body>
            </body>
            <site name="bottom_site" pos="0 0 0" size="0.002" rgba="0 0 0 0"/>
            <site name="top_site" pos="0 0 0.17" size="0.002" rgba="0 0 0 0"/>
            <site name="horizontal_radius_site" pos="0.15 0.16 0" size="0.002" rgba="0 0 0 0"/>
        </body>
    </worldbody>
</mujoco>
