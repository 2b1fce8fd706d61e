<?xml version="1.0"?>
<!--
  Mitsubishi Heavy Industries PA-10, 7 DOF (S1 S2 S3 E1 E2 W1 W2): kinematic model.

  Geometry: parameter set "A" of docs/robot.md, the modified Denavit-Hartenberg
  table (Craig convention) with a_{i-1} = 0 for every joint,
      alpha_{i-1} = 0, -pi/2, pi/2, -pi/2, pi/2, -pi/2, pi/2
      d_i         = 0.317, 0, 0.450, 0, 0.480, 0, 0.070   (metres)
  as published in jmainpri/libmove3d include/arm_models/pa10Const.h
  (base height 0.317, upper arm 0.450, forearm 0.480, wrist 0.070) and
  valterfc/Anthropomorphism Arm/modelMitsubishiPA10.m (the alpha column).

  Every link frame is parallel to the base frame in the zero posture (the arm
  pointing straight up), so the joint axes read z, y, z, y, z, y, z. Each link
  frame origin coincides with the origin of the matching DH frame; link7 (and
  tool0) coincides with DH frame 7, the flange. tests/python/test_robot.py
  checks this against the DH product.

  Position limits (degrees): S1 +-177, S2 +-94, S3 +-174, E1 +-137, E2 +-255,
  W1 +-165, W2 +-255 (all published PA-10 models agree).
  Velocity limits: 3.14159 rad/s (180 deg/s) for every joint, the value of the
  Choreonoid/OpenHRP PA-10 model (share/model/PA10/PA10.body). The manufacturer's
  figures are not public; rpdhmm.robot.load_robot(velocity_limits=...) overrides
  this value for a particular controller.
  Effort values are placeholders required by the URDF format; no dynamics are
  modelled (no inertial elements).

  Geometry (visual = collision): cylinders along each segment of the published
  lengths and spheres at the joints, radii chosen by rpdhmm to enclose a PA-10
  of these proportions (no public source gives the arm's link radii; see
  docs/robot.md): base column r 0.09 m from 0 to 0.25 m and the turning
  shoulder column r 0.08 m up to S1/S2 (0.317 m); shoulder sphere r 0.085 m
  and upper arm r 0.06 m over its 0.450 m; elbow sphere r 0.07 m and forearm
  r 0.05 m over its 0.480 m; wrist sphere r 0.055 m and wrist r 0.045 m over its
  0.070 m to the flange. Links without a shape (link3, link5, link7, tool0)
  are covered by their neighbours' shapes (each turns about its own axis).
-->
<robot name="pa10">
  <material name="pa10_white"><color rgba="0.92 0.92 0.90 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.25"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.25"/></geometry>
    </collision>
  </link>

  <joint name="S1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.317" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0892327760299634" upper="3.0892327760299634" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0 0 -0.0335" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.067"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0335" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.067"/></geometry>
    </collision>
  </link>

  <joint name="S2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6406094968746698" upper="1.6406094968746698" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.085"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.085"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.45"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.45"/></geometry>
    </collision>
  </link>

  <joint name="S3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.450" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0368728984701332" upper="3.0368728984701332" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link3"/>

  <joint name="E1" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3911010752322315" upper="2.3911010752322315" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.24" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.48"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.24" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.48"/></geometry>
    </collision>
  </link>

  <joint name="E2" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.480" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link5"/>

  <joint name="W1" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8797932657906435" upper="2.8797932657906435" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link6">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
      <material name="pa10_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
  </link>

  <joint name="W2" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.070" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link7"/>

  <!-- Tool frame at the flange: z out of the flange, x and y as link7. -->
  <joint name="flange" type="fixed">
    <parent link="link7"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
