<!-- A small test arm in MJCF: hinge, hinge about a tilted axis, slide; armature, damping, ranges -->
<mujoco model="arm3">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 0">
      <inertial pos="0 0 0.02" mass="2.0" diaginertia="0.01 0.01 0.01"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="j1" type="hinge" axis="0 0 1" armature="0.01" damping="0.5" range="-2 2" limited="true"/>
        <inertial pos="0 0.01 0.1" mass="1.2" diaginertia="0.012 0.011 0.002"/>
        <body name="link2" pos="0 0 0.2" euler="0.3 0 0">
          <joint name="j2" type="hinge" axis="0 0.6 0.8" armature="0.02" damping="0.1" range="-1.5 1.5" limited="true"/>
          <inertial pos="0.15 0 0.01" quat="0.9 0.1 0.3 0.2" mass="0.8" diaginertia="0.001 0.004 0.0045"/>
          <body name="slider" pos="0.3 0 0">
            <joint name="j3" type="slide" axis="1 0 0" range="-0.05 0.1" limited="true" armature="0.05"/>
            <inertial pos="0.02 0 0" mass="0.3" diaginertia="0.0001 0.0002 0.0003"/>
            <body name="flange" pos="0.05 0 0.01">
              <inertial pos="0 0 0.01" mass="0.1" diaginertia="0.00002 0.00002 0.00001"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
