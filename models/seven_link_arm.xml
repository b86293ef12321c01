<!-- A seven-joint spatial serial arm (not the paper's), for lhl-mujoco bench's scaling table:
     alternating vertical / horizontal hinge axes like a 7-DoF manipulator, 0.3 m capsule links of
     4.0 ... 1.0 kg (inertia from the geoms), motor armature 0.1 kg m^2, torque motors, RK4 at 10 ms,
     no contacts.  n = 14 states, so the stable critic's quadratic features have p = 435. -->
<mujoco model="seven_link_arm">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <visual><quality shadowsize="1024"/></visual>
  <default>
    <joint type="hinge" damping="0.1" armature="0.1" limited="false"/>
    <geom contype="0" conaffinity="0" type="capsule" size="0.04" rgba="0.3 0.6 0.9 1"/>
    <motor ctrllimited="false" gear="1"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <camera name="front" pos="0 -4 1" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <body name="l1">
      <joint name="j1" axis="0 0 1"/>
      <geom fromto="0 0 0 0 0 0.3" mass="4.0"/>
      <body name="l2" pos="0 0 0.3">
        <joint name="j2" axis="0 1 0"/>
        <geom fromto="0 0 0 0 0 0.3" mass="3.5"/>
        <body name="l3" pos="0 0 0.3">
          <joint name="j3" axis="0 0 1"/>
          <geom fromto="0 0 0 0 0 0.3" mass="3.0"/>
          <body name="l4" pos="0 0 0.3">
            <joint name="j4" axis="0 1 0"/>
            <geom fromto="0 0 0 0 0 0.3" mass="2.5"/>
            <body name="l5" pos="0 0 0.3">
              <joint name="j5" axis="0 0 1"/>
              <geom fromto="0 0 0 0 0 0.3" mass="2.0"/>
              <body name="l6" pos="0 0 0.3">
                <joint name="j6" axis="0 1 0"/>
                <geom fromto="0 0 0 0 0 0.3" mass="1.5"/>
                <body name="l7" pos="0 0 0.3">
                  <joint name="j7" axis="0 0 1"/>
                  <geom fromto="0 0 0 0 0 0.3" mass="1.0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1"/>
    <motor joint="j2"/>
    <motor joint="j3"/>
    <motor joint="j4"/>
    <motor joint="j5"/>
    <motor joint="j6"/>
    <motor joint="j7"/>
  </actuator>
</mujoco>
