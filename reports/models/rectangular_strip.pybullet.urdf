<?xml version="1.0"?>
<!-- crossval PyBullet engine, scenario rectangular_strip: 10 links, stiffness rule f1f2-matched (scale 1.0057154672384334).
     SI units; z up; the prismatic joint 'drop' points down, so its position is y1. Load with
     URDF_USE_INERTIA_FROM_FILE and useFixedBase. Not in this file (crossval applies them as joint torques
     each step, TORQUE_CONTROL): the cushion force on 'drop', the hinge springs [np.float64(41.19410553808624), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312), np.float64(20.59705276904312)] N m/rad,
     the rank-one mode corrections [0.16013329020929676] N m/rad along [[np.float64(1.0), np.float64(0.5889067164037529), np.float64(0.19312664905817187), np.float64(-0.1611519152356233), np.float64(-0.44261939124552147), np.float64(-0.6237811585475863), np.float64(-0.6880460720135351), np.float64(-0.6342935774858632), np.float64(-0.47851417119363054), np.float64(-0.25250151524040976)]],
     and the damping beta K with beta = 0.0 s. -->
<robot name="rectangular_strip">
  <link name="world"/>
  <link name="main_body"><inertial><origin xyz="0.0 0 0"/><mass value="10.0"/><inertia ixx="0.016666666666666666" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="0.016666666666666666"/></inertial></link>
  <joint name="drop" type="prismatic"><parent link="world"/><child link="main_body"/><origin xyz="0 0 0"/><axis xyz="0 0 -1"/><limit lower="1" upper="-1" effort="0" velocity="0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link0"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge0" type="continuous"><parent link="main_body"/><child link="link0"/><origin xyz="0.0 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link1"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge1" type="continuous"><parent link="link0"/><child link="link1"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link2"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link3"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge3" type="continuous"><parent link="link2"/><child link="link3"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link4"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge4" type="continuous"><parent link="link3"/><child link="link4"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link5"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge5" type="continuous"><parent link="link4"/><child link="link5"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link6"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge6" type="continuous"><parent link="link5"/><child link="link6"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link7"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge7" type="continuous"><parent link="link6"/><child link="link7"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link8"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge8" type="continuous"><parent link="link7"/><child link="link8"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="link9"><inertial><origin xyz="0.004 0 0"/><mass value="0.0004736000000000001"/><inertia ixx="2.5258666666666672e-09" ixy="0" ixz="0" iyy="2.5258666666666672e-09" iyz="0" izz="2.5258666666666672e-09"/></inertial></link>
  <joint name="hinge9" type="continuous"><parent link="link8"/><child link="link9"/><origin xyz="0.008 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>
  <link name="tip_mass"><inertial><origin xyz="0.0 0 0"/><mass value="0.005"/><inertia ixx="0.0" ixy="0" ixz="0" iyy="0.0" iyz="0" izz="0.0"/></inertial></link>
  <joint name="tip" type="fixed"><parent link="link9"/><child link="tip_mass"/><origin xyz="0.008 0 0"/></joint>
</robot>
