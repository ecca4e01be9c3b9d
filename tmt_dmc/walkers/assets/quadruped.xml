<!--
  tmt_dmc quadruped: a dog-like walker with the proportions, masses, joint ranges and
  actuator limits of a Unitree Go1 (about 12 kg).

  Sources for the figures below:
  - Unitree's public go1_description URDF (github.com/unitreerobotics/unitree_ros,
    robots/go1_description/urdf/go1.urdf): link masses (trunk 5.204 kg, hip 0.68 kg,
    thigh 1.009 kg, calf 0.196 kg), inertias, hip offsets (+-0.1881 m, +-0.04675 m),
    thigh offset 0.08 m, thigh and calf lengths 0.213 m, joint ranges
    (abduction +-0.863 rad, hip -0.686..4.501 rad, knee -2.818..-0.888 rad) and
    torque limits (23.7 N m hip and abduction, 35.55 N m knee).
  - MuJoCo Menagerie's unitree_go1 model (BSD-3), derived from that URDF: foot sphere
    radius 0.023 m, home pose (0, 0.9, -1.8) at a torso height of 0.27 m.
  - Unitree's Go1 datasheet: about 12 kg, 645 x 280 x 400 mm standing.

  Written for cheap simulation: capsule and sphere collision geometry, contacts only
  against the world (contype 1, conaffinity 0 on every walker geom), no frictionloss.
  The hip flexion range is narrowed to -1.0..2.6 rad and the knee range kept, so that
  references stay physically sensible for a dog-like gait.
  Joint conventions (Go1's): positive hip flexion swings the foot backwards, the knee
  is negative when bent, and the knees point backwards on all four legs.
-->
<mujoco model="quadruped">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="quadruped">
      <geom contype="1" conaffinity="0" condim="3" friction="0.9 0.02 0.01" material="coat"/>
      <joint type="hinge" axis="0 1 0" damping="1.0" armature="0.01"/>
      <position kp="60" forcerange="-23.7 23.7"/>
      <site group="4" rgba="0.9 0.2 0.2 0.3"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
        <position ctrlrange="-0.863 0.863"/>
      </default>
      <default class="hip">
        <joint range="-1.0 2.6"/>
        <position ctrlrange="-1.0 2.6"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888"/>
        <position ctrlrange="-2.818 -0.888" forcerange="-35.55 35.55"/>
      </default>
      <default class="thigh">
        <geom type="capsule" size="0.022" fromto="0 0 0 0 0 -0.19"/>
        <site type="capsule" size="0.03" fromto="0 0 0 0 0 -0.2"/>
      </default>
      <default class="calf">
        <geom type="capsule" size="0.014" fromto="0 0 0 0 0 -0.19" material="paw"/>
        <site type="capsule" size="0.025" fromto="0 0 0.01 0 0 -0.15"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.023" pos="0 0 -0.213" friction="1.0 0.02 0.01" material="paw"/>
        <site type="sphere" size="0.03" pos="0 0 -0.213"/>
      </default>
      <default class="ornament">
        <geom contype="0" conaffinity="0" mass="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="coat" rgba="0.78 0.55 0.30 1"/>
    <material name="paw" rgba="0.30 0.22 0.15 1"/>
    <material name="nose" rgba="0.1 0.08 0.07 1"/>
  </asset>

  <worldbody>
    <body name="torso" childclass="quadruped">
      <camera name="egocentric" pos="0.33 0 0.07" xyaxes="0 -1 0 0 0 1" fovy="80"/>
      <camera name="side" mode="trackcom" pos="0 -1.25 0.45" xyaxes="1 0 0 0 0.35 1" fovy="45"/>
      <camera name="back" mode="trackcom" pos="-1.6 0 0.6" xyaxes="0 -1 0 0.35 0 1" fovy="45"/>
      <inertial pos="0 0 0" mass="5.204" diaginertia="0.016948 0.065719 0.074389"/>
      <geom name="torso" type="box" size="0.19 0.075 0.055"/>
      <geom name="head" type="sphere" size="0.06" pos="0.28 0 0.07"/>
      <geom name="neck" class="ornament" type="capsule" size="0.04" fromto="0.17 0 0.02 0.26 0 0.07"/>
      <geom name="snout" class="ornament" type="capsule" size="0.028" fromto="0.3 0 0.06 0.37 0 0.045"/>
      <geom name="nose" class="ornament" type="sphere" size="0.016" pos="0.38 0 0.05" material="nose"/>
      <geom name="left_ear" class="ornament" type="box" size="0.012 0.02 0.03" pos="0.26 0.04 0.135" euler="0.3 0 0" material="paw"/>
      <geom name="right_ear" class="ornament" type="box" size="0.012 0.02 0.03" pos="0.26 -0.04 0.135" euler="-0.3 0 0" material="paw"/>
      <geom name="tail" class="ornament" type="capsule" size="0.014" fromto="-0.19 0 0.03 -0.3 0 0.12"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <site name="torso_touch" type="box" size="0.2 0.085 0.065"/>
      <site name="head_touch" type="sphere" size="0.07" pos="0.28 0 0.07"/>

      <body name="front_left_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049 -0.0076 0" mass="0.68" diaginertia="0.000734 0.000468 0.000399"/>
        <joint name="front_left_abduction" class="abduction"/>
        <geom name="front_left_shoulder" type="capsule" size="0.04" fromto="0 0 0 0 0.06 0"/>
        <body name="front_left_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.019 -0.03" mass="1.009" diaginertia="0.00479 0.00461 0.000709"/>
          <joint name="front_left_hip" class="hip"/>
          <geom name="front_left_thigh" class="thigh"/>
          <site name="front_left_thigh_touch" class="thigh"/>
          <body name="front_left_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0 -0.146" mass="0.196" diaginertia="0.0015 0.00148 3.6e-05"/>
            <joint name="front_left_knee" class="knee"/>
            <geom name="front_left_calf" class="calf"/>
            <site name="front_left_calf_touch" class="calf"/>
            <geom name="front_left_foot" class="foot"/>
            <site name="front_left_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="front_right_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049 0.0076 0" mass="0.68" diaginertia="0.000734 0.000468 0.000399"/>
        <joint name="front_right_abduction" class="abduction"/>
        <geom name="front_right_shoulder" type="capsule" size="0.04" fromto="0 0 0 0 -0.06 0"/>
        <body name="front_right_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.019 -0.03" mass="1.009" diaginertia="0.00479 0.00461 0.000709"/>
          <joint name="front_right_hip" class="hip"/>
          <geom name="front_right_thigh" class="thigh"/>
          <site name="front_right_thigh_touch" class="thigh"/>
          <body name="front_right_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0 -0.146" mass="0.196" diaginertia="0.0015 0.00148 3.6e-05"/>
            <joint name="front_right_knee" class="knee"/>
            <geom name="front_right_calf" class="calf"/>
            <site name="front_right_calf_touch" class="calf"/>
            <geom name="front_right_foot" class="foot"/>
            <site name="front_right_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="hind_left_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049 -0.0076 0" mass="0.68" diaginertia="0.000734 0.000468 0.000399"/>
        <joint name="hind_left_abduction" class="abduction"/>
        <geom name="hind_left_haunch" type="capsule" size="0.04" fromto="0 0 0 0 0.06 0"/>
        <body name="hind_left_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.019 -0.03" mass="1.009" diaginertia="0.00479 0.00461 0.000709"/>
          <joint name="hind_left_hip" class="hip"/>
          <geom name="hind_left_thigh" class="thigh"/>
          <site name="hind_left_thigh_touch" class="thigh"/>
          <body name="hind_left_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0 -0.146" mass="0.196" diaginertia="0.0015 0.00148 3.6e-05"/>
            <joint name="hind_left_knee" class="knee"/>
            <geom name="hind_left_calf" class="calf"/>
            <site name="hind_left_calf_touch" class="calf"/>
            <geom name="hind_left_foot" class="foot"/>
            <site name="hind_left_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="hind_right_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049 0.0076 0" mass="0.68" diaginertia="0.000734 0.000468 0.000399"/>
        <joint name="hind_right_abduction" class="abduction"/>
        <geom name="hind_right_haunch" type="capsule" size="0.04" fromto="0 0 0 0 -0.06 0"/>
        <body name="hind_right_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.019 -0.03" mass="1.009" diaginertia="0.00479 0.00461 0.000709"/>
          <joint name="hind_right_hip" class="hip"/>
          <geom name="hind_right_thigh" class="thigh"/>
          <site name="hind_right_thigh_touch" class="thigh"/>
          <body name="hind_right_calf" pos="0 0 -0.213">
            <inertial pos="0.0043 0 -0.146" mass="0.196" diaginertia="0.0015 0.00148 3.6e-05"/>
            <joint name="hind_right_knee" class="knee"/>
            <geom name="hind_right_calf" class="calf"/>
            <site name="hind_right_calf_touch" class="calf"/>
            <geom name="hind_right_foot" class="foot"/>
            <site name="hind_right_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="front_left_abduction" joint="front_left_abduction" class="abduction"/>
    <position name="front_left_hip" joint="front_left_hip" class="hip"/>
    <position name="front_left_knee" joint="front_left_knee" class="knee"/>
    <position name="front_right_abduction" joint="front_right_abduction" class="abduction"/>
    <position name="front_right_hip" joint="front_right_hip" class="hip"/>
    <position name="front_right_knee" joint="front_right_knee" class="knee"/>
    <position name="hind_left_abduction" joint="hind_left_abduction" class="abduction"/>
    <position name="hind_left_hip" joint="hind_left_hip" class="hip"/>
    <position name="hind_left_knee" joint="hind_left_knee" class="knee"/>
    <position name="hind_right_abduction" joint="hind_right_abduction" class="abduction"/>
    <position name="hind_right_hip" joint="hind_right_hip" class="hip"/>
    <position name="hind_right_knee" joint="hind_right_knee" class="knee"/>
  </actuator>

  <sensor>
    <touch name="front_left_foot_touch" site="front_left_foot"/>
    <touch name="front_right_foot_touch" site="front_right_foot"/>
    <touch name="hind_left_foot_touch" site="hind_left_foot"/>
    <touch name="hind_right_foot_touch" site="hind_right_foot"/>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <velocimeter name="velocimeter" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <touch name="torso_touch" site="torso_touch"/>
    <touch name="head_touch" site="head_touch"/>
    <touch name="front_left_thigh_touch" site="front_left_thigh_touch"/>
    <touch name="front_right_thigh_touch" site="front_right_thigh_touch"/>
    <touch name="hind_left_thigh_touch" site="hind_left_thigh_touch"/>
    <touch name="hind_right_thigh_touch" site="hind_right_thigh_touch"/>
    <touch name="front_left_calf_touch" site="front_left_calf_touch"/>
    <touch name="front_right_calf_touch" site="front_right_calf_touch"/>
    <touch name="hind_left_calf_touch" site="hind_left_calf_touch"/>
    <touch name="hind_right_calf_touch" site="hind_right_calf_touch"/>
    <!-- Actuator torques, for the transition tensor's effort (sum of |torque| dt). -->
    <actuatorfrc name="front_left_abduction_force" actuator="front_left_abduction"/>
    <actuatorfrc name="front_left_hip_force" actuator="front_left_hip"/>
    <actuatorfrc name="front_left_knee_force" actuator="front_left_knee"/>
    <actuatorfrc name="front_right_abduction_force" actuator="front_right_abduction"/>
    <actuatorfrc name="front_right_hip_force" actuator="front_right_hip"/>
    <actuatorfrc name="front_right_knee_force" actuator="front_right_knee"/>
    <actuatorfrc name="hind_left_abduction_force" actuator="hind_left_abduction"/>
    <actuatorfrc name="hind_left_hip_force" actuator="hind_left_hip"/>
    <actuatorfrc name="hind_left_knee_force" actuator="hind_left_knee"/>
    <actuatorfrc name="hind_right_abduction_force" actuator="hind_right_abduction"/>
    <actuatorfrc name="hind_right_hip_force" actuator="hind_right_hip"/>
    <actuatorfrc name="hind_right_knee_force" actuator="hind_right_knee"/>
  </sensor>
</mujoco>
