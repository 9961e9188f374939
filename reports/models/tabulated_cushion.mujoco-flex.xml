<mujoco model="tabulated_cushion">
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
    <general name="cushion" joint="drop" biastype="user" gainprm="0" biasprm="10000 72000000 0 1 0 1"/>
  </actuator>

  <custom>
    <numeric name="cushion_curve" size="94" data="31 0 0.002 0.004 0.006 0.008 0.01 0.012 0.014 0.016 0.018 0.02 0.022 0.024 0.026 0.028 0.03 0.032 0.034 0.036 0.038 0.04 0.042 0.044 0.046 0.048 0.05 0.052 0.054 0.056 0.058 0.06 0 600 1200 1220 1240 1260 1280 1300 1320 1340 1360 1380 1400 1420 1440 1460 1480 1500 1520 1540 1560 1763.65 2451.08 3860.23 6346.06 10438.1 16926.4 26989.3 42385.1 65736.5 100956 300000 300000 19354.8 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 10000 18211.5 157107 462036 899340 1.54642e+06 2.5094e+06 3.94478e+06 6.08541e+06 9.27843e+06 1.40416e+07 2.0577e+07"/>
  </custom>

  <keyframe>
    <key name="impact" qvel="3.43103 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
