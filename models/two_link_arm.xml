<!--
  The two-link arm of the LHL-OAT paper, eqs (38)-(40).

  Two 1 kg point masses sit at the tips of massless 1 m links; joint angles are measured
  from the horizontal, gravity 9.8 m/s^2 acts in the arm's vertical (x-z) plane.  With
  these numbers M(q) = [[3 + 2 cos q2, 1 + cos q2], [1 + cos q2, 1]] and the gravity terms
  are 19.6 cos q1 + 9.8 cos(q1 + q2) and 9.8 cos(q1 + q2), exactly as in the paper.

  Point masses: inertiafromgeom="false", one <inertial pos="1 0 0" mass="1"> per link and a
  tiny diagonal inertia of 1e-15 (MuJoCo rejects less; it adds 2*I_yy to the mass matrix).
  No damping, armature, friction, joint limits or contacts.  Two unlimited torque motors.
  The hinge axis is -y so that a positive angle raises the link (counter-clockwise as seen
  by the "front" camera, which looks along +y).
-->
<mujoco model="two_link_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>

  <visual>
    <quality shadowsize="1024"/>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.35 0.35 0.38" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0" mass="0"/>
    <motor ctrllimited="false" gear="1"/>
  </default>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.32 0.42 0.55" rgb2="0.05 0.06 0.09" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.17 0.19 0.22" rgb2="0.22 0.24 0.27" width="512" height="512" mark="edge" markrgb="0.3 0.33 0.37"/>
    <material name="grid" texture="grid" texrepeat="6 6" reflectance="0.15"/>
    <material name="wall" rgba="0.12 0.13 0.15 1"/>
    <material name="link1" rgba="0.90 0.45 0.15 1" specular="0.4" shininess="0.5"/>
    <material name="link2" rgba="0.20 0.55 0.85 1" specular="0.4" shininess="0.5"/>
    <material name="joint" rgba="0.85 0.85 0.88 1" specular="0.6" shininess="0.8"/>
    <material name="mass" rgba="0.95 0.95 0.95 1" specular="0.7" shininess="0.9"/>
  </asset>

  <worldbody>
    <light name="key" pos="1.5 -4 4" dir="-0.3 1 -1" diffuse="0.8 0.8 0.8" castshadow="true"/>
    <geom name="floor" type="plane" pos="0 0 -2.3" size="4 4 0.1" material="grid"/>
    <geom name="backdrop" type="box" pos="0 0.4 0" size="3 0.02 2.3" material="wall"/>
    <geom name="base" type="cylinder" pos="0 0.15 0" zaxis="0 1 0" size="0.12 0.12" material="joint"/>
    <camera name="front" pos="0 -6.2 0" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <camera name="perspective" pos="3.0 -6.3 1.7" xyaxes="0.903 0.43 0 -0.102 0.214 0.972" fovy="45"/>

    <body name="link1" pos="0 0 0">
      <joint name="shoulder"/>
      <inertial pos="1 0 0" mass="1" diaginertia="1e-15 1e-15 1e-15"/>
      <geom name="link1" type="capsule" fromto="0 0 0 1 0 0" size="0.045" material="link1"/>
      <geom name="mass1" type="sphere" pos="1 0 0" size="0.09" material="mass"/>
      <body name="link2" pos="1 0 0">
        <joint name="elbow"/>
        <inertial pos="1 0 0" mass="1" diaginertia="1e-15 1e-15 1e-15"/>
        <geom name="link2" type="capsule" fromto="0 0 0 1 0 0" size="0.04" material="link2"/>
        <geom name="mass2" type="sphere" pos="1 0 0" size="0.09" material="mass"/>
        <site name="tip" pos="1 0 0" size="0.02"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>
</mujoco>
