<mujoco model="tabulated_cushion">
  <!--
    crossval MuJoCo engine, scenario tabulated_cushion: 10 links, stiffness rule f1f2-matched (scale 1.00581547886).
    SI units; z up; the slide 'drop' points down, so its qpos is y1.
    Tendons 'mode<n>': a rank-one stiffness along M phi_n, which moves mode n only.
    Actuator 'cushion': F(y1) = k0 y1 + e y1^3 as a user bias (mjcb_act_bias), zero without the callback.
    Keyframe 'impact': zero deformation, every point moving down at v0 = sqrt(2 g H).
    Numbers carry the 6 significant digits of MuJoCo's writer: for viewing; the engine compiles its spec.
  -->
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="2.98846e-06" gravity="0 0 0">
    <flag contact="disable"/>
  </option>

  <size nkey="1"/>

  <default>
    <geom contype="0" conaffinity="0"/>
  </default>

  <worldbody>
    <body name="main_body">
      <inertial pos="0 0 0" mass="10" diaginertia="0.0166667 0.0166667 0.0166667"/>
      <joint name="drop" type="slide" axis="0 0 -1"/>
      <geom name="main_body" size="0.05 0.05 0.05" pos="-0.05 0 0" type="box" rgba="0.6 0.6 0.7 1"/>
      <body name="link0">
        <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
        <joint name="hinge0" stiffness="2559.49" axis="0 1 0"/>
        <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
        <body name="link1" pos="0.01 0 0">
          <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
          <joint name="hinge1" stiffness="1279.74" axis="0 1 0"/>
          <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
          <body name="link2" pos="0.01 0 0">
            <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
            <joint name="hinge2" stiffness="1279.74" axis="0 1 0"/>
            <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <body name="link3" pos="0.01 0 0">
              <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
              <joint name="hinge3" stiffness="1279.74" axis="0 1 0"/>
              <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
              <body name="link4" pos="0.01 0 0">
                <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                <joint name="hinge4" stiffness="1279.74" axis="0 1 0"/>
                <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                <body name="link5" pos="0.01 0 0">
                  <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                  <joint name="hinge5" stiffness="1279.74" axis="0 1 0"/>
                  <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                  <body name="link6" pos="0.01 0 0">
                    <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                    <joint name="hinge6" stiffness="1279.74" axis="0 1 0"/>
                    <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                    <body name="link7" pos="0.01 0 0">
                      <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                      <joint name="hinge7" stiffness="1279.74" axis="0 1 0"/>
                      <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                      <body name="link8" pos="0.01 0 0">
                        <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                        <joint name="hinge8" stiffness="1279.74" axis="0 1 0"/>
                        <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                        <body name="link9" pos="0.01 0 0">
                          <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                          <joint name="hinge9" stiffness="1279.74" axis="0 1 0"/>
                          <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                          <body name="tip_mass" pos="0.01 0 0">
                            <inertial pos="0 0 0" mass="0.02" diaginertia="0 0 0"/>
                            <geom size="0.006" rgba="0.8 0.3 0.2 1"/>
                            <site name="tip"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="mode2" stiffness="9.89409" springlength="0">
      <joint joint="hinge0" coef="1"/>
      <joint joint="hinge1" coef="0.587084"/>
      <joint joint="hinge2" coef="0.189697"/>
      <joint joint="hinge3" coef="-0.165646"/>
      <joint joint="hinge4" coef="-0.44732"/>
      <joint joint="hinge5" coef="-0.627685"/>
      <joint joint="hinge6" coef="-0.690278"/>
      <joint joint="hinge7" coef="-0.634433"/>
      <joint joint="hinge8" coef="-0.476899"/>
      <joint joint="hinge9" coef="-0.250462"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="cushion" joint="drop" biastype="user" gainprm="0" biasprm="10000 72000000 0 1 0 1"/>
  </actuator>

  <custom>
    <numeric name="cushion_curve" size="94" data="31 0 0.002 0.004 0.006 0.008 0.01 0.012 0.014 0.016 0.018 0.02 0.022 0.024 0.026 0.028 0.03 0.032 0.034 0.036 0.038 0.04 0.042 0.044 0.046 0.048 0.05 0.052 0.054 0.056 0.058 0.06 0 600 1200 1220 1240 1260 1280 1300 1320 1340 1360 1380 1400 1420 1440 1460 1480 1500 1520 1540 1560 1763.65 2451.08 3860.23 6346.06 10438.1 16926.4 26989.3 42385.1 65736.5 100956 300000 300000 19354.8 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 18211.5 157107 462036 899340 1.54642e+06 2.5094e+06 3.94478e+06 6.08541e+06 9.27843e+06 1.40416e+07 2.0577e+07"/>
  </custom>

  <keyframe>
    <key name="impact" qvel="3.43103 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
