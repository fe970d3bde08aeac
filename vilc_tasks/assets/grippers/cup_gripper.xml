<mujoco model="cup_gripper">
    <!-- A cup on an L-bracket: the bracket carries the cup 0.2 m beside the flange so that objects
         dropped from above miss the arm. The gripper frame's z axis points out of the flange
         (down in the default Panda pose), so the cup opens towards -z of this frame. -->
    <worldbody>
        <body name="cup_gripper" pos="0 0 0" quat="1 0 0 0">
            <site name="ft_frame" pos="0 0 0" size="0.01 0.01 0.01" rgba="1 0 0 1" type="sphere" group="1"/>
            <inertial pos="0.1 0 0.03" mass="0.4" diaginertia="0.002 0.004 0.004"/>
            <geom name="bracket" type="box" pos="0.1 0 0.02" size="0.11 0.015 0.008" rgba="0.3 0.3 0.35 1" contype="0" conaffinity="0" group="1"/>
            <geom name="cup_bottom" type="box" pos="0.2 0 0.03" size="0.065 0.065 0.006" rgba="0.8 0.8 0.85 1" group="0" friction="0.8 0.005 0.0001" solref="0.004 1"/>
            <geom name="cup_wall_px" type="box" pos="0.265 0 -0.01" size="0.006 0.07 0.045" rgba="0.8 0.8 0.85 0.6" group="0" solref="0.004 1"/>
            <geom name="cup_wall_nx" type="box" pos="0.135 0 -0.01" size="0.006 0.07 0.045" rgba="0.8 0.8 0.85 0.6" group="0" solref="0.004 1"/>
            <geom name="cup_wall_py" type="box" pos="0.2 0.065 -0.01" size="0.07 0.006 0.045" rgba="0.8 0.8 0.85 0.6" group="0" solref="0.004 1"/>
            <geom name="cup_wall_ny" type="box" pos="0.2 -0.065 -0.01" size="0.07 0.006 0.045" rgba="0.8 0.8 0.85 0.6" group="0" solref="0.004 1"/>
            <body name="eef" pos="0.2 0 0.024" quat="1 0 0 0">
                <site name="grip_site" pos="0 0 0" size="0.01 0.01 0.01" rgba="1 0 0 0.5" type="sphere" group="1"/>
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
