<!--
  Cartpole swing-up of the PETS paper (Chua et al. 2018), written from its constants.

  State: qpos = [x (slider, m), theta (hinge, rad)], qvel = [xdot, thetadot].
  theta = 0 is the pole hanging straight down; the hinge axis is +y, so the tip sits at
  (x - 0.6 sin theta, z = -0.6 cos theta) and theta = pi is upright (checked in tests/test_tasks.py).

  Masses: the motor pushes up to gear * 3 = 300 N and the hinge has damping 1 N m s/rad, so a
  ~1 kg cart / ~0.1 kg pole would be flung into the slider limits at tens of m/s and the pole
  would be overdamped (it cannot swing under gravity). A 10 kg cart and a 5 kg pole keep the
  scale of the classic gym/PETS cartpole, whose capsules at density 1000 weigh about that.
-->
<mujoco model="pets_cartpole_swingup">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.02" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.0 1"/>
  </default>
  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="rail" type="capsule" fromto="-2.6 0 0 2.6 0 0" size="0.02" rgba="0.3 0.3 0.7 1"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" range="-2.5 2.5" damping="0"/>
      <geom name="cart" type="box" size="0.15 0.08 0.06" mass="10"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" limited="false" damping="1"/>
        <geom name="cpole" type="capsule" fromto="0 0 0 0 0 -0.6" size="0.045" mass="5" rgba="0 0.7 0.7 1"/>
        <site name="tip" pos="0 0 -0.6" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slider" gear="100" ctrllimited="true" ctrlrange="-3 3"/>
  </actuator>
</mujoco>
