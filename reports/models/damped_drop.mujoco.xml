<mujoco model="damped_drop">
  <!--
    crossval MuJoCo engine, scenario damped_drop: 10 links, stiffness rule f1f2-matched (scale 1.00581547886).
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
        <joint name="hinge0" stiffness="2559.49" damping="0.0832905" axis="0 1 0"/>
        <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
        <body name="link1" pos="0.01 0 0">
          <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
          <joint name="hinge1" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
          <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
          <body name="link2" pos="0.01 0 0">
            <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
            <joint name="hinge2" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
            <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <body name="link3" pos="0.01 0 0">
              <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
              <joint name="hinge3" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
              <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
              <body name="link4" pos="0.01 0 0">
                <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                <joint name="hinge4" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
                <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                <body name="link5" pos="0.01 0 0">
                  <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                  <joint name="hinge5" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
                  <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                  <body name="link6" pos="0.01 0 0">
                    <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                    <joint name="hinge6" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
                    <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                    <body name="link7" pos="0.01 0 0">
                      <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                      <joint name="hinge7" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
                      <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                      <body name="link8" pos="0.01 0 0">
                        <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                        <joint name="hinge8" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
                        <geom size="0.003 0.005" pos="0.005 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                        <body name="link9" pos="0.01 0 0">
                          <inertial pos="0.005 0 0" mass="0.00221954" diaginertia="9.98791e-09 1.84961e-08 1.84961e-08"/>
                          <joint name="hinge9" stiffness="1279.74" damping="0.0416453" axis="0 1 0"/>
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
    <fixed name="mode2" stiffness="9.89409" damping="0.000321972" springlength="0">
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
    <general name="cushion" joint="drop" biastype="user" gainprm="0" biasprm="10000 72000000 0 1 150"/>
  </actuator>

  <keyframe>
    <key name="impact" qvel="3.43103 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
