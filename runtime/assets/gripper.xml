<!--
  A parallel two-finger gripper for skilang's runtime (tool "gripper", runtime/tools.py), sized
  like a Franka Hand: 0.70 kg in all, 80 mm stroke, 100 mm from the flange to the grasp centre.

  Frame: the root body `base` is the robot's flange frame (runtime/tools.py attaches it there):
  z points away from the flange along the tool, the fingers close along y. The grasp centre, the
  centre between the two finger pads, is on the z axis 0.100 m from the flange. A 60 mm peg
  grasped 15 mm below its top sticks out 33 mm below the fingers; its top stays 25 mm clear of
  the palm.

  Fingers: each on a slide joint (m; 0 = closed, pads meeting at y = 0; 0.04 = fully open, 80 mm
  between the pads), driven by its own position actuator (ctrl = target position). A finger
  blocked by an object saturates its actuator, so it squeezes with exactly its force limit,
  `forcerange`, the grasp force the runtime sets through `model.actuator_forcerange` (the 20 N
  here is the default): kp = 30 kN/m saturates at up to 70 N (the runtime's largest grasp force)
  on anything wider than 2 x 70 / kp = 4.7 mm. The joints' viscous damping (100 N s/m) caps the
  closing speed at force / damping (0.2 m/s at 20 N). The armature, 1 kg, is the reflected
  inertia of a spindle drive, and it matters for stability: MuJoCo's implicitfast integrator
  applies the damping implicitly after the contact solver, so a ratio timestep x damping / mass
  much above 0.1 (0.67 with a 0.1 kg armature) makes a finger pressed on a fixture chatter; here
  it is 0.095, and the explicit position feedback is far inside its limit (1 ms x 169 rad/s).

  Geometry is boxes only. Each finger's pad is three ribs (`left_pad0..2`, 20 x 3 x 6 mm, 9 mm
  apart along z): MuJoCo's cylinder-box contact is one point per geom pair, and on one flat
  24 mm pad that point wanders along the peg's line of contact, so the peg rocked and slid out
  of a 20 N grasp under 10 N; three ribs give three fixed contacts per finger. The pads are the
  gripper's rubber and keep their own contact material (the builder gives them the robot's
  collision classes only; every other geom gets runtime/contact.py's settings): sliding friction
  1.0, torsional 0.005 m, rolling 0.0001 m, condim 4, and a stiff solimp (0.999, 0.9999),
  which govern the pads' contacts through `priority` (MuJoCo 4.1 removed `solmix`, which did
  the same by mixing). MuJoCo's soft friction lets a held object creep at a speed
  proportional to the load and to the contact's regularisation (1 - d) / d: under 10 N axial +
  2 N lateral for 5 s a peg crept 2.3 mm with the scene's solimp (0.95, 0.99), 0.04 mm with this
  one (tests/test_gripper.py, the no-slip test). condim: with condim 3 the peg turned about the
  pad normal 0.12 deg in that test, with 4 (torsional friction) 0.08 deg, with 6 (rolling
  friction too) exactly as with 4, so 4, the scene's.

  Inertias: explicit (the geoms carry no mass), the palm as a uniform 50 x 90 x 60 mm box of
  0.60 kg, each finger and its pad as a uniform 20 x 13 x 52 mm box of 0.05 kg.
-->
<mujoco model="gripper">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="pad">
      <geom type="box" size="0.01 0.0015 0.003" contype="2" conaffinity="1" condim="4"
            friction="1 0.005 0.0001" solref="0.004 1" solimp="0.999 0.9999 0.001 0.5 2"
            priority="1" rgba="0.1 0.1 0.1 1" mass="0"/>
    </default>
  </default>

  <worldbody>
    <body name="base">
      <inertial mass="0.6" pos="0 0 0.03" diaginertia="5.85e-4 3.05e-4 5.3e-4"/>
      <geom name="palm" type="box" size="0.025 0.045 0.03" pos="0 0 0.03"
            contype="2" conaffinity="1" condim="4" rgba="0.25 0.25 0.28 1" mass="0"/>
      <body name="left_finger" pos="0 0 0.06">
        <inertial mass="0.05" pos="0 0.0065 0.026" diaginertia="1.197e-5 1.293e-5 2.37e-6"/>
        <joint name="left" type="slide" axis="0 1 0" range="0 0.04" damping="100"
               armature="1"/>
        <geom name="left_finger" type="box" size="0.01 0.005 0.026" pos="0 0.008 0.026"
              contype="2" conaffinity="1" condim="4" rgba="0.6 0.6 0.62 1" mass="0"/>
        <geom name="left_pad0" class="pad" pos="0 0.0015 0.031"/>
        <geom name="left_pad1" class="pad" pos="0 0.0015 0.04"/>
        <geom name="left_pad2" class="pad" pos="0 0.0015 0.049"/>
      </body>
      <body name="right_finger" pos="0 0 0.06">
        <inertial mass="0.05" pos="0 -0.0065 0.026" diaginertia="1.197e-5 1.293e-5 2.37e-6"/>
        <joint name="right" type="slide" axis="0 -1 0" range="0 0.04" damping="100"
               armature="1"/>
        <geom name="right_finger" type="box" size="0.01 0.005 0.026" pos="0 -0.008 0.026"
              contype="2" conaffinity="1" condim="4" rgba="0.6 0.6 0.62 1" mass="0"/>
        <geom name="right_pad0" class="pad" pos="0 -0.0015 0.031"/>
        <geom name="right_pad1" class="pad" pos="0 -0.0015 0.04"/>
        <geom name="right_pad2" class="pad" pos="0 -0.0015 0.049"/>
      </body>
    </body>
  </worldbody>

  <!-- The fingers are coupled like a parallel gripper's rack and pinion: each has its own
       actuator, and the linkage keeps them symmetric about the grasp centre (without it, a
       grasped object would float along the closing axis under any sideways force, both
       force-saturated fingers moving with it). It couples the fingers to each other only:
       nothing holds a grasped object but the pads' contacts and their friction. -->
  <equality>
    <joint name="finger_linkage" joint1="left" joint2="right" polycoef="0 1 0 0 0"/>
  </equality>

  <actuator>
    <position name="left" joint="left" kp="30000" ctrlrange="0 0.04" forcerange="-20 20"/>
    <position name="right" joint="right" kp="30000" ctrlrange="0 0.04" forcerange="-20 20"/>
  </actuator>
</mujoco>
