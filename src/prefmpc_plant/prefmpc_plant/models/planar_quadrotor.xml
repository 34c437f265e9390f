<!-- A planar quadrotor (prefmpc_plant.mujoco_models.planar_quadrotor): a 0.5 kg body of 0.3 m
     span moving in the x-z plane, two rotors at its ends, each pushing along the body's own z
     axis. qpos = (x [m], z [m], pitch [rad]). Each rotor's thrust is hover + ctrl (an affine
     bias of m g / 2 = 2.4525 N), so ctrl = 0 hovers: the operating point qpos = 0, ctrl = 0 is
     an equilibrium. The thrust turns with the body: the plant is nonlinear in the pitch. -->
<mujoco model="planar_quadrotor">
  <option timestep="0.025" integrator="Euler" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="body">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <geom name="frame" type="box" size="0.15 0.05 0.02" mass="0.5" contype="0" conaffinity="0"/>
      <site name="left" pos="-0.15 0 0"/>
      <site name="right" pos="0.15 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust_left" site="left" gear="0 0 1 0 0 0" ctrlrange="-2 2"
             ctrllimited="true" biastype="affine" biasprm="2.4525 0 0"/>
    <general name="thrust_right" site="right" gear="0 0 1 0 0 0" ctrlrange="-2 2"
             ctrllimited="true" biastype="affine" biasprm="2.4525 0 0"/>
  </actuator>
</mujoco>
