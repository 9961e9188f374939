<mujoco model="unilateral_e_1000">
  <compiler angle="radian"/>

  <option timestep="8.94246e-07" gravity="0 0 0">
    <flag contact="disable"/>
  </option>

  <size nkey="1"/>

  <worldbody>
    <body name="main_body">
      <inertial pos="0 0 0" mass="10.0006" diaginertia="0.0166676 0.0166676 0.0166676"/>
      <joint name="drop" type="slide" axis="0 0 -1"/>
      <geom name="main_body" size="0.05 0.05 0.05" pos="-0.05 0 0" type="box" contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1" mass="0"/>
      <body name="beam_2" pos="0.005 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x1" type="slide" axis="1 0 0"/>
        <joint name="z1" type="slide"/>
      </body>
      <body name="beam_3" pos="0.01 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x2" type="slide" axis="1 0 0"/>
        <joint name="z2" type="slide"/>
      </body>
      <body name="beam_4" pos="0.015 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x3" type="slide" axis="1 0 0"/>
        <joint name="z3" type="slide"/>
      </body>
      <body name="beam_5" pos="0.02 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x4" type="slide" axis="1 0 0"/>
        <joint name="z4" type="slide"/>
      </body>
      <body name="beam_6" pos="0.025 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x5" type="slide" axis="1 0 0"/>
        <joint name="z5" type="slide"/>
      </body>
      <body name="beam_7" pos="0.03 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x6" type="slide" axis="1 0 0"/>
        <joint name="z6" type="slide"/>
      </body>
      <body name="beam_8" pos="0.035 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x7" type="slide" axis="1 0 0"/>
        <joint name="z7" type="slide"/>
      </body>
      <body name="beam_9" pos="0.04 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x8" type="slide" axis="1 0 0"/>
        <joint name="z8" type="slide"/>
      </body>
      <body name="beam_10" pos="0.045 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x9" type="slide" axis="1 0 0"/>
        <joint name="z9" type="slide"/>
      </body>
      <body name="beam_11" pos="0.05 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x10" type="slide" axis="1 0 0"/>
        <joint name="z10" type="slide"/>
      </body>
      <body name="beam_12" pos="0.055 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x11" type="slide" axis="1 0 0"/>
        <joint name="z11" type="slide"/>
      </body>
      <body name="beam_13" pos="0.06 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x12" type="slide" axis="1 0 0"/>
        <joint name="z12" type="slide"/>
      </body>
      <body name="beam_14" pos="0.065 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x13" type="slide" axis="1 0 0"/>
        <joint name="z13" type="slide"/>
      </body>
      <body name="beam_15" pos="0.07 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x14" type="slide" axis="1 0 0"/>
        <joint name="z14" type="slide"/>
      </body>
      <body name="beam_16" pos="0.075 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x15" type="slide" axis="1 0 0"/>
        <joint name="z15" type="slide"/>
      </body>
      <body name="beam_17" pos="0.08 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x16" type="slide" axis="1 0 0"/>
        <joint name="z16" type="slide"/>
      </body>
      <body name="beam_18" pos="0.085 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x17" type="slide" axis="1 0 0"/>
        <joint name="z17" type="slide"/>
      </body>
      <body name="beam_19" pos="0.09 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x18" type="slide" axis="1 0 0"/>
        <joint name="z18" type="slide"/>
      </body>
      <body name="beam_20" pos="0.095 0 0">
        <inertial pos="0 0 0" mass="0.00110977" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x19" type="slide" axis="1 0 0"/>
        <joint name="z19" type="slide"/>
      </body>
      <body name="beam_21" pos="0.1 0 0">
        <inertial pos="0 0 0" mass="0.0205549" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="x20" type="slide" axis="1 0 0"/>
        <joint name="z20" type="slide"/>
        <site name="tip"/>
      </body>
    </body>
    <body name="beam_twist_1">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_2">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_3">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_4">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_5">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_6">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_7">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_8">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_9">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_10">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_11">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_12">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_13">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_14">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_15">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_16">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_17">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_18">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist_19">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
    <body name="beam_twist">
      <inertial pos="0 0 0" mass="1e-09" diaginertia="2.14286e-07 2.14286e-07 2.14286e-07"/>
    </body>
  </worldbody>

  <deformable>
    <flex name="beam" dim="1" radius="0.003" rgba="0.7 0.7 0.75 1" body="main_body main_body beam_2 beam_3 beam_4 beam_5 beam_6 beam_7 beam_8 beam_9 beam_10 beam_11 beam_12 beam_13 beam_14 beam_15 beam_16 beam_17 beam_18 beam_19 beam_20 beam_21" vertex="-5e-09 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0" element="0 1 1 2 2 3 3 4 4 5 5 6 6 7 7 8 8 9 9 10 10 11 11 12 12 13 13 14 14 15 15 16 16 17 17 18 18 19 19 20 20 21">
      <contact contype="0" conaffinity="0"/>
      <elasticity young="2e+11" poisson="0.3"/>
      <edge stiffness="1.13097e+09"/>
    </flex>
  </deformable>

  <actuator>
    <general name="cushion" joint="drop" biastype="user" gainprm="0" biasprm="10000 1000000000 0 1"/>
  </actuator>

  <keyframe>
    <key name="impact" qvel="3.43103 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
