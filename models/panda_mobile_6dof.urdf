<?xml version="1.0"?>
<!-- A 7-DoF Franka Emika Panda on a compliant mobile platform, the platform's suspension
     (tyre compliance) modelled as a 6-DoF elastic base: surge, sway, heave, roll, pitch,
     yaw. With panda_mobile_6dof.overlay.toml (stiffness, damping, gravity, tool frame).
     The same robot with a 3-DoF base (heave, roll, pitch) is panda_mobile_3dof.urdf.
     Units SI; no meshes.

     The elastic base: six passive joints at the centre of the wheel contacts on the
     ground (z = 0): prismatic along x, y, z, then revolute about x (roll), y (pitch),
     z (yaw). Their limits only describe the range the model is meant for (the simulator
     does not enforce them). -->
<robot name="panda_mobile_6dof">
  <link name="world"/>
  <joint name="base_x" type="prismatic"><parent link="world"/><child link="base_virtual0"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.05" upper="0.05" effort="10000" velocity="1"/></joint>
  <link name="base_virtual0"/>
  <joint name="base_y" type="prismatic"><parent link="base_virtual0"/><child link="base_virtual1"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.05" upper="0.05" effort="10000" velocity="1"/></joint>
  <link name="base_virtual1"/>
  <joint name="base_z" type="prismatic"><parent link="base_virtual1"/><child link="base_virtual2"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.05" upper="0.05" effort="10000" velocity="1"/></joint>
  <link name="base_virtual2"/>
  <joint name="base_roll" type="revolute"><parent link="base_virtual2"/><child link="base_virtual3"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.1" upper="0.1" effort="10000" velocity="1"/></joint>
  <link name="base_virtual3"/>
  <joint name="base_pitch" type="revolute"><parent link="base_virtual3"/><child link="base_virtual4"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.1" upper="0.1" effort="10000" velocity="1"/></joint>
  <link name="base_virtual4"/>
  <joint name="base_yaw" type="revolute"><parent link="base_virtual4"/><child link="platform"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="10000" velocity="1"/></joint>
  <!-- ASSUMPTION (the platform): a box-like mobile base of 80 kg, 0.80 m long (x),
       0.60 m wide (y), its body from 0.15 m to 0.50 m above the ground, as a uniform box:
       centre of mass 0.325 m above the ground, ixx = m(w² + h²)/12, iyy = m(l² + h²)/12,
       izz = m(l² + w²)/12 with h = 0.35 m. The platform frame's origin is the centre of
       its four wheel contacts on the ground, which is where the elastic joints act. -->
  <link name="platform">
    <inertial><origin xyz="0 0 0.325" rpy="0 0 0"/><mass value="80.0"/>
      <inertia ixx="3.216667" ixy="0" ixz="0" iyy="5.083333" iyz="0" izz="6.666667"/></inertial>
  </link>
  <!-- ============================== the arm (identical in panda_mobile_3dof.urdf and
       panda_mobile_6dof.urdf; a test checks it) ==============================

       Kinematics and joint limits: Franka Emika Panda, as in franka_ros/franka_description
       (panda_arm.xacro): the URDF link frames panda_link1..7 are the frames of the
       modified (Craig) Denavit-Hartenberg table
         a     = 0, 0, 0, 0.0825, -0.0825, 0, 0.088 m
         d     = 0.333, 0, 0.316, 0, 0.384, 0, 0 m, flange 0.107 m
         alpha = 0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2
       Limits: position (rad) and velocity (rad/s) from the Franka datasheet as in
       franka_description; effort 87 N·m (joints 1-4), 12 N·m (joints 5-7).

       Inertial parameters: C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca,
       "Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible
       Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4):4147-4154, 2019,
       supplementary material Tables VIII and IX (as transcribed in the authors' repository
       github.com/marcocognetti/FrankaEmikaPandaDynModel, matlab/ConvertDynPars2VREP):
       mass (kg), centre of mass (m, link frame) and the inertia tensor about the centre
       of mass (kg·m², axes parallel to the link frame, so rpy = 0 below). Used verbatim.
       Caveats:
       - Link 1 turns only about the vertical joint-1 axis on a fixed base, so only its
         izz + m(cx² + cy²) is identifiable there; its mass, cz, ixx, iyy, ixy, ixz, iyz
         are the feasible values the optimisation returned, not measurements. On an elastic
         base they do enter the dynamics (e.g. ixx = 0.70 kg·m² is large for a 5 kg link).
       - No Franka Hand is modelled; whether Gaz et al.'s link-7 values include a mounted
         end effector is not stated in the sources above. The scenarios add a 2 kg payload
         at the tool frame instead.
       - Motor (rotor) inertia, friction and joint elasticity are not modelled. -->
  <joint name="panda_mount" type="fixed">
    <!-- ASSUMPTION: the arm's base (panda_link0) on top of the platform, 0.2 m ahead of
         its centre. panda_link0's own mass is lumped into the platform's 80 kg. -->
    <parent link="platform"/><child link="panda_link0"/>
    <origin xyz="0.2 0 0.5" rpy="0 0 0"/>
  </joint>
  <link name="panda_link0"/>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link1">
    <inertial><origin xyz="3.875e-03 2.081e-03 0" rpy="0 0 0"/><mass value="4.970684"/>
      <inertia ixx="7.0337e-01" ixy="-1.3900e-04" ixz="6.7720e-03" iyy="7.0661e-01" iyz="1.9169e-02" izz="9.1170e-03"/></inertial>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <inertial><origin xyz="-3.141e-03 -2.872e-02 3.495e-03" rpy="0 0 0"/><mass value="0.646926"/>
      <inertia ixx="7.9620e-03" ixy="-3.9250e-03" ixz="1.0254e-02" iyy="2.8110e-02" iyz="7.0400e-04" izz="2.5995e-02"/></inertial>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <inertial><origin xyz="2.7518e-02 3.9252e-02 -6.6502e-02" rpy="0 0 0"/><mass value="3.228604"/>
      <inertia ixx="3.7242e-02" ixy="-4.7610e-03" ixz="-1.1396e-02" iyy="3.6155e-02" iyz="-1.2805e-02" izz="1.0830e-02"/></inertial>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <inertial><origin xyz="-5.317e-02 1.04419e-01 2.7454e-02" rpy="0 0 0"/><mass value="3.587895"/>
      <inertia ixx="2.5853e-02" ixy="7.7960e-03" ixz="-1.3320e-03" iyy="1.9552e-02" iyz="8.6410e-03" izz="2.8323e-02"/></inertial>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link5">
    <inertial><origin xyz="-1.1953e-02 4.1065e-02 -3.8437e-02" rpy="0 0 0"/><mass value="1.225946"/>
      <inertia ixx="3.5549e-02" ixy="-2.1170e-03" ixz="-4.0370e-03" iyy="2.9474e-02" iyz="2.2900e-04" izz="8.6270e-03"/></inertial>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <inertial><origin xyz="6.0149e-02 -1.4117e-02 -1.0517e-02" rpy="0 0 0"/><mass value="1.666555"/>
      <inertia ixx="1.9640e-03" ixy="1.0900e-04" ixz="-1.1580e-03" iyy="4.3540e-03" iyz="3.4100e-04" izz="5.4330e-03"/></inertial>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <inertial><origin xyz="1.0517e-02 -4.252e-03 6.1597e-02" rpy="0 0 0"/><mass value="7.35522e-01"/>
      <inertia ixx="1.2516e-02" ixy="-4.2800e-04" ixz="-1.1960e-03" iyy="1.0027e-02" iyz="-7.4100e-04" izz="4.8150e-03"/></inertial>
  </link>
  <joint name="panda_joint8" type="fixed">
    <!-- the flange, 0.107 m along joint 7's axis -->
    <parent link="panda_link7"/><child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="tool_joint" type="fixed">
    <!-- ASSUMPTION: the tool centre point of a Franka Hand (franka_description: 0.1034 m
         beyond the flange, turned -pi/4 about its axis); the hand's mass is not modelled. -->
    <parent link="panda_link8"/><child link="tool"/>
    <origin xyz="0 0 0.1034" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="tool"/>
</robot>
