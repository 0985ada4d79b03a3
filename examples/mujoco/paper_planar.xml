<!--
  The paper's planar system (Ott, Albu-Schäffer, Hirzinger, IROS 2006, Sec. IV) as
  reconstructed in shared/paper/NOTES.md §7 and models/paper_planar.toml, for MuJoCo.

  A RECONSTRUCTION: the paper's Fig. 2 parameters are lost; these are flexbase's values.
  Vertical xy plane, gravity 9.81 m/s² along −y, every joint a hinge about z. Joint zero
  points the whole chain straight up (+y), as in flexbase's model, so qpos is flexbase's q:
  (x_b, θ1, θ2, θ3) in rad.

  - base_tilt: the elastic base at the origin O, a passive hinge with the spring and
    damper K_b = 10000 N·m/rad, D_b = 1400 N·m·s/rad (springref 0), no armature. It
    carries a rigid massless 1.0 m column with a 100 kg point mass at its top B.
  - joint1..3 at B: links 0.5, 0.5, 0.2 m with point masses 5 kg (mid link 1), 5 kg (mid
    link 2), 2.5 kg (end of link 3); a motor with gear 1 on each (ctrl = torque, N·m).
  - Point masses: MuJoCo needs a positive inertia for a moving body, so each mass carries
    1e-9 kg·m² about each axis. Against the chain's inertia about its joints (≥ 0.1 kg·m²
    for link 3 alone) that is ≤ 1e-8 relative; it does not enter the statics at all.
  - Site `tool` at the end of link 3 (flexbase's frame `tool`); geoms are visual only
    (massless, contacts disabled).

  Simulated with RK4 at 1 ms, as flexbase's paper runs.
-->
<mujoco model="paper_planar">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 -9.81 0">
    <flag contact="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" limited="false" armature="0" damping="0" frictionloss="0"/>
    <geom type="capsule" size="0.02" contype="0" conaffinity="0" mass="0" rgba="0.6 0.6 0.7 1"/>
    <motor ctrllimited="false" gear="1"/>
  </default>
  <worldbody>
    <light pos="0 1 4" dir="0 0 -1"/>
    <geom name="ground_marker" type="box" pos="0 -0.05 0" size="0.3 0.05 0.05" rgba="0.3 0.3 0.3 1"/>
    <body name="column" pos="0 0 0">
      <joint name="base_tilt" stiffness="10000" damping="1400" springref="0"/>
      <inertial pos="0 1 0" mass="100" diaginertia="1e-9 1e-9 1e-9"/>
      <geom name="column" fromto="0 0 0 0 1 0" size="0.04"/>
      <body name="link1" pos="0 1 0">
        <joint name="joint1"/>
        <inertial pos="0 0.25 0" mass="5" diaginertia="1e-9 1e-9 1e-9"/>
        <geom name="link1" fromto="0 0 0 0 0.5 0"/>
        <body name="link2" pos="0 0.5 0">
          <joint name="joint2"/>
          <inertial pos="0 0.25 0" mass="5" diaginertia="1e-9 1e-9 1e-9"/>
          <geom name="link2" fromto="0 0 0 0 0.5 0"/>
          <body name="link3" pos="0 0.5 0">
            <joint name="joint3"/>
            <inertial pos="0 0.2 0" mass="2.5" diaginertia="1e-9 1e-9 1e-9"/>
            <geom name="link3" fromto="0 0 0 0 0.2 0" size="0.015"/>
            <site name="tool" pos="0 0.2 0" size="0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="joint1" joint="joint1"/>
    <motor name="joint2" joint="joint2"/>
    <motor name="joint3" joint="joint3"/>
  </actuator>
</mujoco>
