<!-- A three-link planar arm (not the paper's): shows that the controller, the scenarios and
     g(x) from MuJoCo's mass matrix work for any fully actuated MJCF.  Point masses of 1, 0.8
     and 0.5 kg at the tips of massless 0.7 m links, vertical plane, torque motors. -->
<mujoco model="three_link_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>
  <visual><quality shadowsize="1024"/></visual>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" limited="false"/>
    <geom contype="0" conaffinity="0" mass="0" type="capsule" size="0.035" rgba="0.3 0.6 0.9 1"/>
    <motor ctrllimited="false" gear="1"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <camera name="front" pos="0 -5 0" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <body name="l1">
      <joint name="j1"/>
      <inertial pos="0.7 0 0" mass="1" diaginertia="1e-15 1e-15 1e-15"/>
      <geom fromto="0 0 0 0.7 0 0"/>
      <body name="l2" pos="0.7 0 0">
        <joint name="j2"/>
        <inertial pos="0.7 0 0" mass="0.8" diaginertia="1e-15 1e-15 1e-15"/>
        <geom fromto="0 0 0 0.7 0 0"/>
        <body name="l3" pos="0.7 0 0">
          <joint name="j3"/>
          <inertial pos="0.7 0 0" mass="0.5" diaginertia="1e-15 1e-15 1e-15"/>
          <geom fromto="0 0 0 0.7 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1"/>
    <motor joint="j2"/>
    <motor joint="j3"/>
  </actuator>
</mujoco>
