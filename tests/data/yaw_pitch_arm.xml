<!-- A test arm (not shipped): two joints, the first turning about the vertical so that no gravity
     acts on it, and no actuators (lhl-mujoco adds a torque motor per joint). -->
<mujoco model="yaw_pitch">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.8"><flag contact="disable"/></option>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <body name="base">
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0.05 0 0.15" mass="0.5" diaginertia="0.02 0.02 0.02"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.04"/>
      <body name="arm" pos="0 0 0.3">
        <joint name="pitch" type="hinge" axis="0 -1 0" range="-1.2 1.5"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03"/>
      </body>
    </body>
  </worldbody>
</mujoco>
