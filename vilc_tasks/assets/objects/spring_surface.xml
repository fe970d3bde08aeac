<mujoco model="spring_surface">
    <!-- A flat plate on a vertical spring-damper slide: the surface's stiffness and damping are the
         joint's, so the contact force is k * deflection + d * deflection rate, exactly. The plate is
         gravity-compensated so that the spring rests at zero deflection. -->
    <worldbody>
        <body>
            <body name="object" pos="0 0 0">
                <geom name="stand" type="box" pos="0 0 -0.05" size="0.16 0.16 0.04" rgba="0.35 0.35 0.35 1" group="0" contype="0" conaffinity="0"/>
                <body name="plate" pos="0 0 0" gravcomp="1">
                    <joint name="press" type="slide" axis="0 0 1" range="-0.05 0.01" stiffness="1000" damping="5" armature="0"/>
                    <inertial pos="0 0 -0.005" mass="0.2" diaginertia="0.0015 0.0015 0.003"/>
                    <geom name="plate" type="box" pos="0 0 -0.005" size="0.15 0.15 0.005" rgba="0.55 0.7 0.55 1" group="0" contype="0" conaffinity="0"/>
                    <site name="top_centre" pos="0 0 0" size="0.003" rgba="1 0 0 0"/>
                </body>
            </body>
            <site name="bottom_site" pos="0 0 -0.09" size="0.002" rgba="0 0 0 0"/>
            <site name="top_site" pos="0 0 0" size="0.002" rgba="0 0 0 0"/>
            <site name="horizontal_radius_site" pos="0.16 0.16 0" size="0.002" rgba="0 0 0 0"/>
        </body>
    </worldbody>
</mujoco>
