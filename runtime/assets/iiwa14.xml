<!--
  KUKA LBR iiwa 14 R820, torque-controlled, for skilang's runtime.

  Kinematics and inertias are the values of the public MuJoCo Menagerie model (BSD-3-Clause),
  as recorded in shared/REFERENCE.md section 3. Collision geometry is primitives only (capsules
  and spheres, no meshes); joints carry an armature of 0.1 kg m^2 (a realistic reflected motor
  inertia that keeps the wrist quiet at a 2 ms control period) and a viscous damping of
  0.1 Nm s/rad. Actuators are motors with the iiwa's torque limits, so the controller commands
  joint torques directly. The same file is loaded by pinocchio (pin.buildModelFromMJCF): keep it
  free of <include>. MJCF has no element for a joint's velocity limit or a robot's home
  posture: the <custom> numerics `velocity_limits` (rad/s, the arm's joints in order) and `home`
  (rad) hold them, and skilang.runtime.robot reads them with the rest of the arm's description
  (REFERENCE section 3: 85, 85, 100, 75, 130, 135, 135 deg/s).

  Frames: the base frame is the world frame at the robot's mounting point, z up. The tool
  flange site `flange` is 45 mm along link7's z axis; tools hang below it along +z of the
  flange frame.
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10">
    <flag multiccd="disable" nativeccd="disable"/>
  </option>

  <default>
    <default class="iiwa">
      <joint axis="0 0 1" armature="0.1" damping="0.1"/>
      <geom type="capsule" contype="2" conaffinity="1" group="1" rgba="0.9 0.5 0.1 1"
            condim="4" friction="0.5 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <motor ctrllimited="true"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="iiwa">
      <inertial mass="5.0" pos="-0.1 0 0.07" diaginertia="0.05 0.06 0.03"/>
      <geom name="base_col" type="cylinder" size="0.09 0.075" pos="0 0 0.075"/>
      <body name="link1" pos="0 0 0.1575">
        <inertial mass="5.76" pos="0 -0.03 0.12" diaginertia="0.0333 0.033 0.0123"/>
        <joint name="joint1" range="-2.96706 2.96706"/>
        <geom name="link1_col" size="0.07" fromto="0 0 0.03 0 0 0.19"/>
        <body name="link2" pos="0 0 0.2025" quat="0 0 1 1">
          <inertial mass="6.35" pos="0.0003 0.059 0.042" quat="0 0 1 1"
                    diaginertia="0.0305 0.0304 0.011"/>
          <joint name="joint2" range="-2.0944 2.0944"/>
          <geom name="link2_col" size="0.07" fromto="0 0 0 0 0.17 0.04"/>
          <body name="link3" pos="0 0.2045 0" quat="0 0 1 1">
            <inertial mass="3.5" pos="0 0.03 0.13" diaginertia="0.025 0.0238 0.0076"/>
            <joint name="joint3" range="-2.96706 2.96706"/>
            <geom name="link3_col" size="0.065" fromto="0 0 0.03 0 0 0.19"/>
            <body name="link4" pos="0 0 0.2155" quat="1 1 0 0">
              <inertial mass="3.5" pos="0 0.067 0.034" quat="1 1 0 0"
                        diaginertia="0.017 0.0164 0.006"/>
              <joint name="joint4" range="-2.0944 2.0944"/>
              <geom name="link4_col" size="0.065" fromto="0 0 0 0 0.16 0.03"/>
              <body name="link5" pos="0 0.1845 0" quat="0 0 1 1">
                <inertial mass="3.5" pos="0.0001 0.021 0.076" diaginertia="0.01 0.0087 0.00449"/>
                <joint name="joint5" range="-2.96706 2.96706"/>
                <geom name="link5_col" size="0.06" fromto="0 0 0.03 0 0 0.17"/>
                <body name="link6" pos="0 0 0.2155" quat="1 1 0 0">
                  <inertial mass="1.8" pos="0 0.0006 0.0004" quat="1 1 0 0"
                            diaginertia="0.0049 0.0047 0.0036"/>
                  <joint name="joint6" range="-2.0944 2.0944"/>
                  <geom name="link6_col" type="sphere" size="0.07"/>
                  <body name="link7" pos="0 0.081 0" quat="0 0 1 1">
                    <inertial mass="1.2" pos="0 0 0.02" diaginertia="0.001 0.001 0.001"/>
                    <joint name="joint7" range="-3.05433 3.05433"/>
                    <geom name="link7_col" type="cylinder" size="0.045 0.02" pos="0 0 0.025"/>
                    <site name="flange" pos="0 0 0.045" size="0.01" rgba="1 0 0 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <custom>
    <numeric name="velocity_limits" data="1.4835298641951802 1.4835298641951802 1.7453292519943295 1.3089969389957472 2.2689280275926285 2.356194490192345 2.356194490192345"/>
    <numeric name="home" data="0 0.785398 0 -1.5708 0 0.785398 0"/>
  </custom>

  <actuator>
    <motor class="iiwa" name="joint1" joint="joint1" ctrlrange="-320 320"/>
    <motor class="iiwa" name="joint2" joint="joint2" ctrlrange="-320 320"/>
    <motor class="iiwa" name="joint3" joint="joint3" ctrlrange="-176 176"/>
    <motor class="iiwa" name="joint4" joint="joint4" ctrlrange="-176 176"/>
    <motor class="iiwa" name="joint5" joint="joint5" ctrlrange="-110 110"/>
    <motor class="iiwa" name="joint6" joint="joint6" ctrlrange="-40 40"/>
    <motor class="iiwa" name="joint7" joint="joint7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
