<!--
  Pendulum whose mechanics match gymnasium's Pendulum-v1 (classic_control/pendulum.py):

      thdot' = clip(thdot + (3 g / (2 l) sin(th) + 3 / (m l^2) u) dt, -8, 8)
      th'    = th + thdot' dt                       (semi-implicit Euler, dt = 0.05)

  with g = 10, m = 1, l = 1, u in [-2, 2], th = 0 upright, positive counter-clockwise.

  Body: a thin uniform rod of mass 1 and length 1 hinged at one end. Its centre of mass
  sits at 0.5 along the rod and its inertia about the hinge is m l^2 / 3 = 1/3
  (1/12 about the centre of mass + m (l/2)^2). The gravity torque about the hinge is
  m g (l/2) sin(th) = 5 sin(th), so  th_ddot = (5 sin(th) + u) / (1/3) = 15 sin(th) + 3 u,
  which is exactly Pendulum-v1's right-hand side.

  The rod points along +z at qpos = 0 (upright); the hinge axis is +y, so a positive
  rotation moves the tip towards +x and gravity (-z) produces +5 sin(th), i.e. the upright
  position is unstable, as in Pendulum-v1.

  MuJoCo's "Euler" integrator is semi-implicit (qvel first, then qpos with the new qvel);
  with no damping, armature or friction there is no implicit part. The velocity clip at 8
  rad/s is applied by MujocoPendulumEnv (it re-integrates qpos with the clipped qvel, which
  is what Pendulum-v1 does).
-->
<mujoco model="gtmbmf_pendulum">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10">
    <!-- nothing touches anything; keep the solver out of the way -->
    <flag contact="disable"/>
  </option>

  <default>
    <joint damping="0" armature="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0"/>
  </default>

  <visual>
    <global offwidth="500" offheight="500"/>
  </visual>

  <worldbody>
    <light name="top" pos="0 -2 3" dir="0 1 -1"/>
    <camera name="front" pos="0 -3.5 0" xyaxes="1 0 0 0 0 1"/>
    <geom name="pivot" type="cylinder" pos="0 0 0" euler="1.5707963267948966 0 0"
          size="0.05 0.05" rgba="0.2 0.2 0.2 1"/>
    <body name="rod" pos="0 0 0">
      <joint name="hinge" type="hinge" pos="0 0 0" axis="0 1 0"/>
      <!-- 1/12 = 0.083333333333333333; the third (axial) moment is tiny but positive -->
      <inertial pos="0 0 0.5" mass="1"
                diaginertia="0.083333333333333333 0.083333333333333333 1e-6"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 1" size="0.04" rgba="0.8 0.3 0.3 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrlrange="-2 2" ctrllimited="true"/>
  </actuator>
</mujoco>
