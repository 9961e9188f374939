<?xml version="1.0"?>
<!-- crossval PyBullet engine, scenario damped_drop: 10 links, stiffness rule f1f2-matched (scale 1.0058154788560247).
     SI units; z up; the prismatic joint 'drop' points down, so its position is y1. Load with
     URDF_USE_INERTIA_FROM_FILE and useFixedBase. Not in this file (crossval applies them as joint torques
     each step, TORQUE_CONTROL): the cushion force on 'drop', the hinge springs [np.float64(2559.4886405852), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926), np.float64(1279.7443202926)] N m/rad,
     the rank-one mode corrections [9.894091583173097] N m/rad along [[np.float64(1.0), np.float64(0.5870844384097214), np.float64(0.1896973122858373), np.float64(-0.16564582665263947), np.float64(-0.44732023773722346), np.float64(-0.6276847394644435), np.float64(-0.6902782373809477), np.float64(-0.6344332358070851), np.float64(-0.4768987462167998), np.float64(-0.25046228034667634)]],
     and the damping beta K with beta = 3.2541870548959104e-05 s. -->
<robot name="damped_drop">
  <link name="world"/>
  <link name="main_body"><inertial><origin xyz="0.0 0 0"/><mass value="10.0"/><inertia ixx="0.016666666666666666" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="0.016666666666666666"/></inertial></link>
  <joint name="drop" type="prismatic"><parent link="world"/><child link="main_body"/><origin xyz="0 0 0"/><axis xyz="0 0 -1"/><limit lower="1" upper="-1" effort="0" velocity="0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link0"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge0" type="continuous"><parent link="main_body"/><child link="link0"/><origin xyz="0.0 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link1"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge1" type="continuous"><parent link="link0"/><child link="link1"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link2"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link3"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge3" type="continuous"><parent link="link2"/><child link="link3"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link4"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge4" type="continuous"><parent link="link3"/><child link="link4"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link5"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge5" type="continuous"><parent link="link4"/><child link="link5"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link6"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge6" type="continuous"><parent link="link5"/><child link="link6"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link7"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge7" type="continuous"><parent link="link6"/><child link="link7"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link8"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge8" type="continuous"><parent link="link7"/><child link="link8"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link9"><inertial><origin xyz="0.005 0 0"/><mass value="0.002219535209761189"/><inertia ixx="9.98790844392535e-09" ixy="0" ixz="0" iyy="1.8496126748009905e-08" iyz="0" izz="1.8496126748009905e-08"/></inertial></link>
  <joint name="hinge9" type="continuous"><parent link="link8"/><child link="link9"/><origin xyz="0.01 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="tip_mass"><inertial><origin xyz="0.0 0 0"/><mass value="0.02"/><inertia ixx="0.0" ixy="0" ixz="0" iyy="0.0" iyz="0" izz="0.0"/></inertial></link>
  <joint name="tip" type="fixed"><parent link="link9"/><child link="tip_mass"/><origin xyz="0.01 0 0"/></joint>
</robot>
