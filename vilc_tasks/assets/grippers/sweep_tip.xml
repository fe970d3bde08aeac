<mujoco model="sweep_tip">
    <!-- A rod with a spherical tip, 0.12 m out of the flange along the gripper frame's z axis
         (down in the default Panda pose). The end-effector site sits at the sphere's centre; only
         the sphere collides. The contact softness is set by the task's contact pair. -->
    <worldbody>
        <body name="sweep_tip" pos="0 0 0" quat="1 0 0 0">
            <site name="ft_frame" pos="0 0 0" size="0.01 0.01 0.01" rgba="1 0 0 1" type="sphere" group="1"/>
            <inertial pos="0 0 0.07" mass="0.25" diaginertia="0.0006 0.0006 0.0001"/>
            <geom name="rod" type="cylinder" pos="0 0 0.06" size="0.008 0.05" rgba="0.3 0.3 0.35 1" contype="0" conaffinity="0" group="1"/>
            <geom name="tip_visual" type="sphere" pos="0 0 0.12" size="0.015" rgba="0.9 0.4 0.2 1" contype="0" conaffinity="0" group="1"/>
            <geom name="tip" type="sphere" pos="0 0 0.12" size="0.015" rgba="0.9 0.4 0.2 1" contype="0" conaffinity="0" group="0"/>
            <body name="eef" pos="0 0 0.12" quat="1 0 0 0">
                <site name="grip_site" pos="0 0 0" size="0.005 0.005 0.005" rgba="1 0 0 0.5" type="sphere" group="1"/>
                <site name="ee_x" pos="0.1 0 0" size="0.005 .1" quat="0.707105 0 0.707108 0" rgba="1 0 0 0" type="cylinder" group="1"/>
                <site name="ee_y" pos="0 0.1 0" size="0.005 .1" quat="0.707105 0.707108 0 0" rgba="0 1 0 0" type="cylinder" group="1"/>
                <site name="ee_z" pos="0 0 0.1" size="0.005 .1" quat="1 0 0 0" rgba="0 0 1 0" type="cylinder" group="1"/>
                <site name="grip_site_cylinder" pos="0 0 0" size="0.005 10" rgba="0 1 0 0.3" type="cylinder" group="1"/>
            </body>
        </body>
    </worldbody>
    <sensor>
        <force name="force_ee" site="ft_frame"/>
        <torque name="torque_ee" site="ft_frame"/>
    </sensor>
</mujoco>
