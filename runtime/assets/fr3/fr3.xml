<!--
  Franka Research 3 (FR3) arm, torque-controlled, for skilang's runtime.

  Derived from franky-sim 1.0.4's fr3.xml (PyPI, Apache-2.0), itself from MuJoCo Menagerie's
  franka_fr3 (Copyright 2026 Google DeepMind), with the collision meshes of
  frankarobotics/franka_description (Copyright 2023 Franka Robotics GmbH); see NOTICE and
  LICENSE beside this file. Changes: the arm alone (the Franka Hand is a tool, built on the
  flange); the collision meshes (STL) also draw the links, the visual OBJ meshes are left out;
  motors with the FR3's joint torque limits (87 Nm, 12 Nm on joints 5-7) instead of position
  actuators, so the controller commands joint torques; the physics options and contact settings
  of skilang's iiwa14.xml (the scene takes them from the robot's file); a `flange` site at the
  flange (link 8 of the URDF: 107 mm along link 7's z axis), turned half a turn about that axis
  so that the flange frame is skilang's convention (the iiwa's: pointing down, its x axis
  backwards, -x of the world) with joint 7 at the middle of its range rather than beyond it;
  the <custom> numerics skilang reads (MJCF has no element for either): `velocity_limits`
  (rad/s, Franka's datasheet as in the URDF: 2.62 rad/s on joints 1-4, 5.26, 4.18, 5.26 on 5-7)
  and `home` (rad: franky-sim's start with joint 7 at 0, the flange pointing down). No dry friction (Menagerie's frictionloss, 0.25-1.14 Nm, left
  out): the FR3 compensates its joints' friction itself, and its torque interface takes "joint-
  level torque commands without gravity and friction" (libfranka's franka::Torques), which is
  the interface skilang's controller drives. Joint ranges, inertias, armature and damping are
  Menagerie's.
-->
<mujoco model="fr3">
  <compiler angle="radian" meshdir="meshes" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10">
    <flag multiccd="disable" nativeccd="disable"/>
  </option>

  <default>
    <default class="fr3">
      <joint axis="0 0 1" damping="0.21" armature="0.195"/>
      <geom type="mesh" contype="2" conaffinity="1" group="1" rgba="0.92 0.92 0.93 1"
            condim="4" friction="0.5 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
            mass="0" density="0"/>
      <motor ctrllimited="true"/>
      <default class="wrist">
        <joint armature="0.074"/>
      </default>
    </default>
  </default>

  <asset>
    <mesh name="link0" file="link0_coll.stl"/>
    <mesh name="link1" file="link1_coll.stl"/>
    <mesh name="link2" file="link2_coll.stl"/>
    <mesh name="link3" file="link3_coll.stl"/>
    <mesh name="link4" file="link4_coll.stl"/>
    <mesh name="link5" file="link5_coll.stl"/>
    <mesh name="link6" file="link6_coll.stl"/>
    <mesh name="link7" file="link7_coll.stl"/>
  </asset>

  <worldbody>
    <body name="base" childclass="fr3">
      <body name="link0">
        <geom name="link0_col" mesh="link0"/>
        <body name="link1" pos="0 0 0.333">
          <inertial pos="4.128e-07 -0.0181251 -0.0386036"
                    quat="0.998098 -0.0605364 0.00380499 0.0110109" mass="2.92747"
                    diaginertia="0.0239286 0.0227246 0.00610634"/>
          <joint name="joint1" range="-2.7437 2.7437"/>
          <geom name="link1_col" mesh="link1"/>
          <body name="link2" quat="1 -1 0 0">
            <inertial pos="0.00318289 -0.0743222 0.00881461"
                      quat="0.502599 0.584437 -0.465998 0.434366" mass="2.93554"
                      diaginertia="0.0629567 0.0411924 0.0246371"/>
            <joint name="joint2" range="-1.7837 1.7837"/>
            <geom name="link2_col" mesh="link2"/>
            <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
              <inertial pos="0.0407016 -0.00482006 -0.0289731"
                        quat="0.921025 -0.244161 0.155272 0.260745" mass="2.2449"
                        diaginertia="0.0267409 0.0189869 0.0171587"/>
              <joint name="joint3" range="-2.9007 2.9007"/>
              <geom name="link3_col" mesh="link3"/>
              <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
                <inertial pos="-0.0459101 0.0630493 -0.00851879"
                          quat="0.438018 0.803311 0.00937812 0.403414" mass="2.6156"
                          diaginertia="0.05139 0.0372717 0.0160047"/>
                <joint name="joint4" range="-3.0421 -0.1518"/>
                <geom name="link4_col" mesh="link4"/>
                <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                  <inertial pos="-0.00160396 0.0292536 -0.0972966"
                            quat="0.919031 0.125604 0.0751531 -0.366003" mass="2.32712"
                            diaginertia="0.0579335 0.0449144 0.0130634"/>
                  <joint name="joint5" class="wrist" range="-2.8065 2.8065"/>
                  <geom name="link5_col" mesh="link5"/>
                  <body name="link6" quat="1 1 0 0">
                    <inertial pos="0.0597131 -0.0410295 -0.0101693"
                              quat="0.621301 0.552665 0.510011 0.220081" mass="1.81704"
                              diaginertia="0.0175039 0.0161123 0.00193529"/>
                    <joint name="joint6" class="wrist" range="0.5445 4.5169"/>
                    <geom name="link6_col" mesh="link6"/>
                    <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                      <inertial pos="0.00452258 0.00862619 -0.0161633"
                                quat="0.727579 0.0978688 -0.24906 0.63168" mass="0.627143"
                                diaginertia="0.000223836 0.000223642 5.64132e-07"/>
                      <joint name="joint7" class="wrist" range="-3.0159 3.0159"
                            />
                      <geom name="link7_col" mesh="link7"/>
                      <site name="flange" pos="0 0 0.107" quat="0 0 0 1" size="0.01" rgba="1 0 0 1"/>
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

  <contact>
    <exclude body1="link0" body2="link1"/>
  </contact>

  <custom>
    <numeric name="velocity_limits" data="2.62 2.62 2.62 2.62 5.26 4.18 5.26"/>
    <numeric name="home" data="0 0 0 -1.57 0 1.57 0"/>
  </custom>

  <actuator>
    <motor class="fr3" name="joint1" joint="joint1" ctrlrange="-87 87"/>
    <motor class="fr3" name="joint2" joint="joint2" ctrlrange="-87 87"/>
    <motor class="fr3" name="joint3" joint="joint3" ctrlrange="-87 87"/>
    <motor class="fr3" name="joint4" joint="joint4" ctrlrange="-87 87"/>
    <motor class="fr3" name="joint5" joint="joint5" ctrlrange="-12 12"/>
    <motor class="fr3" name="joint6" joint="joint6" ctrlrange="-12 12"/>
    <motor class="fr3" name="joint7" joint="joint7" ctrlrange="-12 12"/>
  </actuator>
</mujoco>
