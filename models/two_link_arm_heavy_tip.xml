<!-- The paper's two-link geometry (massless 1 m links, vertical plane, torque motors) with other
     masses: 0.5 kg at the elbow and a 2 kg payload at the tip (the paper: 1 kg and 1 kg).
     M(0) = [[8.5, 4], [4, 2]] (smallest eigenvalue 0.097 kg m^2, the paper arm's 0.17), gravity
     at q = 0: (44.1, 19.6) N m.  Used by examples/scenario_heavy_tip.toml (docs/science-notes.md, round 6). -->
<mujoco model="two_link_arm_heavy_tip">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>
  <visual><quality shadowsize="1024"/></visual>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0" mass="0" type="capsule" size="0.04" rgba="0.9 0.45 0.15 1"/>
    <motor ctrllimited="false" gear="1"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <camera name="front" pos="0 -6.2 0" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <body name="link1">
      <joint name="shoulder"/>
      <inertial pos="1 0 0" mass="0.5" diaginertia="1e-15 1e-15 1e-15"/>
      <geom fromto="0 0 0 1 0 0"/>
      <body name="link2" pos="1 0 0">
        <joint name="elbow"/>
        <inertial pos="1 0 0" mass="2" diaginertia="1e-15 1e-15 1e-15"/>
        <geom fromto="0 0 0 1 0 0" rgba="0.2 0.55 0.85 1"/>
        <geom type="sphere" pos="1 0 0" size="0.12" rgba="0.95 0.95 0.95 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>
</mujoco>
