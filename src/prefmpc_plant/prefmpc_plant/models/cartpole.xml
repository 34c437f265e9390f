<!-- A cart-pole balanced upright (prefmpc_plant.mujoco_models.cartpole): a 1 kg cart on a
     frictionless track, a 0.6 m pole of 0.2 kg on an unactuated hinge, a force on the cart.
     qpos = (cart position [m], pole angle from upright [rad]); upright at qpos = 0 is the
     operating point (an unstable equilibrium). No contacts and no joint limits: the track's end
     and a fallen pole are the plant's recoverable region, not constraints (docs/plants.md). -->
<mujoco model="cartpole">
  <option timestep="0.025" integrator="Euler" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="cart">
      <joint name="cart" type="slide" axis="1 0 0"/>
      <geom name="cart" type="box" size="0.2 0.1 0.05" mass="1.0" contype="0" conaffinity="0"/>
      <body name="pole">
        <joint name="pole" type="hinge" axis="0 1 0"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.6" size="0.02" mass="0.2"
              contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="cart" ctrlrange="-10 10" ctrllimited="true"/>
  </actuator>
</mujoco>
