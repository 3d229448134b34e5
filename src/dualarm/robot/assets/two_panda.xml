<!--
  two_panda.xml: dualarm's built-in default model (Apache-2.0, written for this package).
  Two 7-DoF arms with the Franka Emika Panda's published kinematics (modified DH:
  d1 = 0.333, d3 = 0.316, a4 = 0.0825, a5 = -0.0825, d5 = 0.384, a7 = 0.088, flange 0.107 m),
  joint position limits of the data sheet, capsule geometry, a virtual hand whose TCP is
  0.1034 m beyond the flange, rotated -45 deg about the flange z axis like the Panda hand.
  Bases at y = +0.3 (left, arm 1) and y = -0.3 (right, arm 2), both facing +x (the table).
  Arm geoms do not collide with anything (kinematic-control demo); only the floor and the
  table collide with each other. Velocity actuators (kv) drive all 14 joints; gravity is
  compensated on every arm body (gravcomp).
-->
<mujoco model="two_panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <statistic center="0.35 0 0.45" extent="1.2"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.25 0.3" rgb2="0.28 0.31 0.36"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="6 6" reflectance="0"/>
    <material name="white" rgba="0.93 0.93 0.93 1"/>
    <material name="dark" rgba="0.25 0.25 0.28 1"/>
    <material name="wood" rgba="0.62 0.48 0.34 1"/>
  </asset>
  <default>
    <default class="panda">
      <joint damping="0.5" armature="0.1" limited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" density="800" material="white" group="1"/>
      <site group="3" rgba="1 0.3 0.3 1" size="0.008"/>
      <velocity kv="200" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
      <default class="j1"><joint axis="0 0 1" range="-2.8973 2.8973"/></default>
      <default class="j2"><joint axis="0 0 1" range="-1.7628 1.7628"/></default>
      <default class="j3"><joint axis="0 0 1" range="-2.8973 2.8973"/></default>
      <default class="j4"><joint axis="0 0 1" range="-3.0718 -0.0698"/></default>
      <default class="j5"><joint axis="0 0 1" range="-2.8973 2.8973"/></default>
      <default class="j6"><joint axis="0 0 1" range="-0.0175 3.7525"/></default>
      <default class="j7"><joint axis="0 0 1" range="-2.8973 2.8973"/></default>
      <default class="wrist">
        <velocity kv="50" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
      </default>
    </default>
  </default>
  <worldbody>
    <light name="key" pos="0.4 0 2.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor"/>
    <body name="table" pos="0.55 0 0.2">
      <geom name="table_top" type="box" size="0.3 0.45 0.02" material="wood"/>
      <geom name="table_leg" type="box" pos="0 0 -0.1" size="0.05 0.05 0.09" material="dark"/>
    </body>
    <camera name="overview" pos="1.75 0.95 1.15" xyaxes="-0.48 0.877 0 -0.36 -0.197 0.912"
            fovy="45"/>

    <!-- arm 1: left, base at y = +0.3 -->
    <body name="left_link0" pos="0 0.3 0" childclass="panda">
      <geom name="left_base" type="cylinder" size="0.07 0.05" pos="0 0 0.05" material="dark"/>
      <body name="left_link1" pos="0 0 0.333" gravcomp="1">
        <joint name="left_joint1" class="j1"/>
        <geom fromto="0 0 -0.233 0 0 -0.08" size="0.06"/>
        <body name="left_link2" quat="1 -1 0 0" gravcomp="1">
          <joint name="left_joint2" class="j2"/>
          <geom fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <body name="left_link3" pos="0 -0.316 0" quat="1 1 0 0" gravcomp="1">
            <joint name="left_joint3" class="j3"/>
            <geom fromto="0 0 -0.24 0 0 -0.07" size="0.055"/>
            <geom fromto="0.0825 0 -0.04 0.0825 0 0.04" size="0.05"/>
            <body name="left_link4" pos="0.0825 0 0" quat="1 1 0 0" gravcomp="1">
              <joint name="left_joint4" class="j4"/>
              <geom fromto="-0.0825 0.06 0 -0.0825 0.25 0" size="0.05"/>
              <body name="left_link5" pos="-0.0825 0.384 0" quat="1 -1 0 0" gravcomp="1">
                <joint name="left_joint5" class="j5"/>
                <geom fromto="0 0 -0.24 0 0 -0.06" size="0.045"/>
                <body name="left_link6" quat="1 1 0 0" gravcomp="1">
                  <joint name="left_joint6" class="j6"/>
                  <geom fromto="0 0 -0.04 0 0 0.04" size="0.045"/>
                  <geom fromto="0.088 0 -0.03 0.088 0 0.03" size="0.04"/>
                  <body name="left_link7" pos="0.088 0 0" quat="1 1 0 0" gravcomp="1">
                    <joint name="left_joint7" class="j7"/>
                    <geom fromto="0 0 0 0 0 0.09" size="0.035" material="dark"/>
                    <site name="left_flange" pos="0 0 0.107"/>
                    <body name="left_hand" pos="0 0 0.107" quat="0.92387953251129 0 0 -0.38268343236509"
                          gravcomp="1">
                      <geom type="box" pos="0 0 0.03" size="0.02 0.09 0.02"/>
                      <geom type="box" pos="0 0.02 0.08" size="0.008 0.008 0.03" material="dark"/>
                      <geom type="box" pos="0 -0.02 0.08" size="0.008 0.008 0.03" material="dark"/>
                      <site name="left_tcp" pos="0 0 0.1034"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- arm 2: right, base at y = -0.3 -->
    <body name="right_link0" pos="0 -0.3 0" childclass="panda">
      <geom name="right_base" type="cylinder" size="0.07 0.05" pos="0 0 0.05" material="dark"/>
      <body name="right_link1" pos="0 0 0.333" gravcomp="1">
        <joint name="right_joint1" class="j1"/>
        <geom fromto="0 0 -0.233 0 0 -0.08" size="0.06"/>
        <body name="right_link2" quat="1 -1 0 0" gravcomp="1">
          <joint name="right_joint2" class="j2"/>
          <geom fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <body name="right_link3" pos="0 -0.316 0" quat="1 1 0 0" gravcomp="1">
            <joint name="right_joint3" class="j3"/>
            <geom fromto="0 0 -0.24 0 0 -0.07" size="0.055"/>
            <geom fromto="0.0825 0 -0.04 0.0825 0 0.04" size="0.05"/>
            <body name="right_link4" pos="0.0825 0 0" quat="1 1 0 0" gravcomp="1">
              <joint name="right_joint4" class="j4"/>
              <geom fromto="-0.0825 0.06 0 -0.0825 0.25 0" size="0.05"/>
              <body name="right_link5" pos="-0.0825 0.384 0" quat="1 -1 0 0" gravcomp="1">
                <joint name="right_joint5" class="j5"/>
                <geom fromto="0 0 -0.24 0 0 -0.06" size="0.045"/>
                <body name="right_link6" quat="1 1 0 0" gravcomp="1">
                  <joint name="right_joint6" class="j6"/>
                  <geom fromto="0 0 -0.04 0 0 0.04" size="0.045"/>
                  <geom fromto="0.088 0 -0.03 0.088 0 0.03" size="0.04"/>
                  <body name="right_link7" pos="0.088 0 0" quat="1 1 0 0" gravcomp="1">
                    <joint name="right_joint7" class="j7"/>
                    <geom fromto="0 0 0 0 0 0.09" size="0.035" material="dark"/>
                    <site name="right_flange" pos="0 0 0.107"/>
                    <body name="right_hand" pos="0 0 0.107" quat="0.92387953251129 0 0 -0.38268343236509"
                          gravcomp="1">
                      <geom type="box" pos="0 0 0.03" size="0.02 0.09 0.02"/>
                      <geom type="box" pos="0 0.02 0.08" size="0.008 0.008 0.03" material="dark"/>
                      <geom type="box" pos="0 -0.02 0.08" size="0.008 0.008 0.03" material="dark"/>
                      <site name="right_tcp" pos="0 0 0.1034"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="left_act1" joint="left_joint1" class="panda"/>
    <velocity name="left_act2" joint="left_joint2" class="panda"/>
    <velocity name="left_act3" joint="left_joint3" class="panda"/>
    <velocity name="left_act4" joint="left_joint4" class="panda"/>
    <velocity name="left_act5" joint="left_joint5" class="wrist"/>
    <velocity name="left_act6" joint="left_joint6" class="wrist"/>
    <velocity name="left_act7" joint="left_joint7" class="wrist"/>
    <velocity name="right_act1" joint="right_joint1" class="panda"/>
    <velocity name="right_act2" joint="right_joint2" class="panda"/>
    <velocity name="right_act3" joint="right_joint3" class="panda"/>
    <velocity name="right_act4" joint="right_joint4" class="panda"/>
    <velocity name="right_act5" joint="right_joint5" class="wrist"/>
    <velocity name="right_act6" joint="right_joint6" class="wrist"/>
    <velocity name="right_act7" joint="right_joint7" class="wrist"/>
  </actuator>
  <keyframe>
    <key name="home"
         qpos="-0.35 -0.5 0 -2.2 0 1.7 0.435  0.35 -0.5 0 -2.2 0 1.7 1.135"
         ctrl="0 0 0 0 0 0 0  0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
