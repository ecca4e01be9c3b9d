<!--
  tmt_dmc biped: a humanoid walker of human proportions and masses, 1.70 m and 65 kg,
  with 21 position-controlled joints: per leg a 3-DoF hip (yaw, roll, pitch), a knee and
  a 2-DoF ankle (pitch, roll); a 3-DoF waist (pitch, roll, yaw); per arm a 2-DoF
  shoulder (pitch, roll) and an elbow.

  Sources for the figures below:
  - Segment lengths as fractions of stature H (here H = 1.70 m), D. A. Winter,
    "Biomechanics and Motor Control of Human Movement", 4th ed. (Wiley, 2009), Fig. 4.1:
    thigh 0.245 H (0.42 m, hip to knee), leg 0.246 H (0.42 m, knee to ankle), ankle
    height 0.039 H (0.066 m), foot length 0.152 H (0.26 m), foot width 0.055 H (0.095 m),
    shoulder height 0.818 H (1.39 m), hip height 0.530 H (0.90 m), shoulder width
    0.259 H (the shoulder joint centres at +-0.19 m), hip width 0.191 H across the
    trochanters (the hip joint centres, inside it, at +-0.09 m).
  - Segment masses as fractions of body mass (here 65 kg), P. de Leva, "Adjustments to
    Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):1223-1230
    (1996), Table 4, males: head 6.94 % (4.51 kg), upper trunk 15.96 % and middle trunk
    16.33 % (the chest, 20.98 kg), lower trunk 11.17 % (the pelvis, 7.26 kg), upper arm
    2.71 % (1.76 kg), forearm 1.62 % (1.05 kg), hand 0.61 % (0.40 kg), thigh 14.16 %
    (9.20 kg), shank 4.33 % (2.81 kg), foot 1.37 % (0.89 kg); de Leva's upper arm
    (0.28 m), forearm (0.27 m) and head-and-neck (0.24 m) lengths.
  - Joint ranges, American Academy of Orthopaedic Surgeons norms (Greene & Heckman, "The
    Clinical Measurement of Joint Motion", AAOS 1994) and J. M. Soucie et al., "Range of
    motion measurements: reference values", Haemophilia 17:500-507 (2011): hip flexion
    115 deg, extension 30 deg, abduction 45 deg, adduction 30 deg, rotation 40-45 deg;
    knee 0-140 deg; ankle dorsiflexion 25 deg, plantarflexion 50 deg, inversion 35 deg,
    eversion 20 deg; shoulder flexion 145 deg (of 180), extension 55 deg; elbow 0-145 deg;
    trunk flexion 55 deg, extension 30 deg, lateral bending and rotation 30-35 deg.
  - Torque limits, of the order of adults' maximal joint moments: D. E. Anderson,
    M. L. Madigan and M. A. Nussbaum, "Maximum voluntary joint torque as a function of
    joint angle and angular velocity: model development and application to the lower
    limb", J. Biomech. 40:3105-3113 (2007) (hip, knee and ankle, a few hundred N m at
    most); A. G. Schache et al., "Effect of running speed on lower limb joint kinetics",
    Med. Sci. Sports Exerc. 43(7):1260-1271 (2011) (the peak moments of running at
    3.5 m/s, 2-3 N m/kg at hip, knee and ankle: 130-200 N m at 65 kg); L. J. Askew et
    al., "Isometric elbow strength in normal individuals", Clin. Orthop. 222:261-266
    (1987) (elbow flexion about 70 N m in men). The trunk and shoulder limits are
    typical values of the same order (trunk 100-200 N m, shoulder 50-90 N m), not one
    study's. Limits used: hip pitch 220, hip roll 150, hip yaw 80, knee 220, ankle pitch
    180, ankle roll 60, waist pitch and roll 150, waist yaw 80, shoulder 80, elbow 60 N m.

  The ankle's dorsiflexion range is the weight-bearing one, 40 deg (K. L. Bennell et
  al., "Intra-rater and inter-rater reliability of a weight-bearing lunge measure of
  ankle dorsiflexion", Aust. J. Physiother. 44(3):175-180, 1998): a runner's shin leans
  that far over the flat foot.

  Written for cheap simulation: capsule, sphere and box collision geometry, contacts only
  against the world (contype 1, conaffinity 0 on every walker geom). Each foot is one box
  (its sole), so it rolls heel to toe over the box's back and front bottom edges.
  Position actuators, their gains set so that the reference's PD targets alone hold the
  standing pose: a statue on PD joints stands while the joints' series compliance keeps
  sum_j (M_j g h_j / k_j) below 1 (M_j, h_j the mass above joint j and its height over
  it, k_j the joints' summed kp); here ankles 0.31, knees 0.18, hips 0.08, waist 0.11.
  Damping is the joints' own (integrated implicitly, so stable at any value), not the
  actuators' kv (explicit: it made the light pelvis between waist and hips oscillate at
  a 5 ms step). The armature keeps the light distal joints (ankles, hip yaw) stable.

  Frames and signs: x forward, y to the walker's left, z up. The free body "torso" is the
  pelvis; its origin is midway between the hip joint centres. At zero angles the body
  stands straight with the arms hanging. Every pitch joint turns about +y: positive moves
  the distal segment backwards (hip and shoulder extension, knee flexion, ankle
  plantarflexion, elbow extension from a flexed elbow; so elbow flexion is negative),
  and the waist pitch leans the chest forward. Roll turns about +x (positive moves the
  left limb outward, the right limb inward), yaw about +z.
-->
<mujoco model="biped">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="biped">
      <geom contype="1" conaffinity="0" condim="3" friction="0.9 0.02 0.01" material="skin"/>
      <joint type="hinge" damping="1.0" armature="0.02"/>
      <site group="4" rgba="0.9 0.2 0.2 0.3"/>
      <default class="hip_yaw">
        <joint damping="3" axis="0 0 1" armature="0.05"/>
        <position kp="200" forcerange="-80 80"/>
      </default>
      <default class="hip_roll">
        <joint damping="6" axis="1 0 0"/>
        <position kp="600" forcerange="-150 150"/>
      </default>
      <default class="hip_pitch">
        <joint damping="6" axis="0 1 0" range="-2.0 0.52"/>
        <position kp="800" forcerange="-220 220"/>
      </default>
      <default class="knee">
        <joint damping="5" axis="0 1 0" range="0 2.44"/>
        <position kp="800" forcerange="-220 220"/>
      </default>
      <default class="ankle_pitch">
        <joint damping="3" axis="0 1 0" range="-0.70 0.87" armature="0.06"/>
        <position kp="900" forcerange="-180 180"/>
      </default>
      <default class="ankle_roll">
        <joint damping="2" axis="1 0 0" armature="0.04"/>
        <position kp="300" forcerange="-60 60"/>
      </default>
      <default class="waist_pitch">
        <joint damping="6" axis="0 1 0" range="-0.52 0.96"/>
        <position kp="700" forcerange="-150 150"/>
      </default>
      <default class="waist_roll">
        <joint damping="6" axis="1 0 0" range="-0.52 0.52"/>
        <position kp="600" forcerange="-150 150"/>
      </default>
      <default class="waist_yaw">
        <joint damping="4" axis="0 0 1" range="-0.61 0.61"/>
        <position kp="200" forcerange="-80 80"/>
      </default>
      <default class="shoulder_pitch">
        <joint damping="2" axis="0 1 0" range="-2.53 0.96"/>
        <position kp="200" forcerange="-80 80"/>
      </default>
      <default class="shoulder_roll">
        <joint damping="2" axis="1 0 0"/>
        <position kp="200" forcerange="-80 80"/>
      </default>
      <default class="elbow">
        <joint damping="1" axis="0 1 0" range="-2.53 0"/>
        <position kp="150" forcerange="-60 60"/>
      </default>
      <default class="thigh">
        <geom type="capsule" size="0.07" fromto="0 0 -0.04 0 0 -0.37" mass="9.20"/>
        <site type="capsule" size="0.08" fromto="0 0 -0.04 0 0 -0.37"/>
      </default>
      <default class="shin">
        <geom type="capsule" size="0.045" fromto="0 0 -0.02 0 0 -0.35" mass="2.81" material="cloth"/>
        <site type="capsule" size="0.055" fromto="0 0 -0.02 0 0 -0.31"/>
      </default>
      <default class="foot">
        <!-- The sole: heel 0.05 m behind the ankle, toes 0.21 m ahead, 0.066 m below it. -->
        <geom type="box" size="0.13 0.0475 0.03" pos="0.08 0 -0.036" mass="0.89"
              friction="1.0 0.02 0.01" material="shoe"/>
        <site type="box" size="0.14 0.055 0.04" pos="0.08 0 -0.036"/>
      </default>
      <default class="upper_arm">
        <geom type="capsule" size="0.045" fromto="0 0 0 0 0 -0.25" mass="1.76"/>
        <site type="capsule" size="0.055" fromto="0 0 0 0 0 -0.25"/>
      </default>
      <default class="forearm">
        <geom type="capsule" size="0.035" fromto="0 0 -0.02 0 0 -0.25" mass="1.05"/>
        <site type="capsule" size="0.045" fromto="0 0 -0.02 0 0 -0.25"/>
      </default>
      <default class="hand">
        <geom type="capsule" size="0.035" fromto="0 0 -0.01 0 0 -0.09" mass="0.40"/>
        <site type="capsule" size="0.045" fromto="0 0 -0.01 0 0 -0.09"/>
      </default>
      <default class="ornament">
        <geom contype="0" conaffinity="0" mass="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="skin" rgba="0.80 0.62 0.50 1"/>
    <material name="cloth" rgba="0.25 0.35 0.60 1"/>
    <material name="shirt" rgba="0.75 0.30 0.25 1"/>
    <material name="shoe" rgba="0.15 0.15 0.15 1"/>
    <material name="eye" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="torso" childclass="biped">
      <camera name="side" mode="trackcom" pos="0 -3.0 0.05" xyaxes="1 0 0 0 0.05 1" fovy="45"/>
      <camera name="back" mode="trackcom" pos="-3.8 0 0.5" xyaxes="0 -1 0 0.15 0 1" fovy="45"/>
      <!-- The pelvis (lower trunk): hip joint centres at +-0.09 m, iliac crests 0.15 m up. -->
      <geom name="torso" type="capsule" size="0.10" fromto="0 -0.07 0.06 0 0.07 0.06" mass="7.26"
            material="cloth"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <site name="torso_touch" type="capsule" size="0.11" fromto="0 -0.07 0.06 0 0.07 0.06"/>

      <body name="left_thigh" pos="0 0.09 0">
        <joint name="left_hip_yaw" class="hip_yaw" range="-0.70 0.78"/>
        <joint name="left_hip_roll" class="hip_roll" range="-0.52 0.79"/>
        <joint name="left_hip_pitch" class="hip_pitch"/>
        <geom name="left_thigh" class="thigh" material="cloth"/>
        <site name="left_thigh_touch" class="thigh"/>
        <body name="left_shin" pos="0 0 -0.42">
          <joint name="left_knee" class="knee"/>
          <geom name="left_shin" class="shin"/>
          <site name="left_shin_touch" class="shin"/>
          <body name="left_foot" pos="0 0 -0.42">
            <joint name="left_ankle_pitch" class="ankle_pitch"/>
            <joint name="left_ankle_roll" class="ankle_roll" range="-0.61 0.35"/>
            <geom name="left_foot" class="foot"/>
            <site name="left_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="right_thigh" pos="0 -0.09 0">
        <joint name="right_hip_yaw" class="hip_yaw" range="-0.78 0.70"/>
        <joint name="right_hip_roll" class="hip_roll" range="-0.79 0.52"/>
        <joint name="right_hip_pitch" class="hip_pitch"/>
        <geom name="right_thigh" class="thigh" material="cloth"/>
        <site name="right_thigh_touch" class="thigh"/>
        <body name="right_shin" pos="0 0 -0.42">
          <joint name="right_knee" class="knee"/>
          <geom name="right_shin" class="shin"/>
          <site name="right_shin_touch" class="shin"/>
          <body name="right_foot" pos="0 0 -0.42">
            <joint name="right_ankle_pitch" class="ankle_pitch"/>
            <joint name="right_ankle_roll" class="ankle_roll" range="-0.35 0.61"/>
            <geom name="right_foot" class="foot"/>
            <site name="right_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="chest" pos="0 0 0.12">
        <joint name="waist_pitch" class="waist_pitch"/>
        <joint name="waist_roll" class="waist_roll"/>
        <joint name="waist_yaw" class="waist_yaw"/>
        <!-- Middle and upper trunk, waist (mid-lumbar) to the shoulders 0.37 m above it. -->
        <geom name="chest" type="box" size="0.10 0.15 0.17" pos="0 0 0.20" mass="20.98"
              material="shirt"/>
        <site name="chest_touch" type="box" size="0.11 0.16 0.18" pos="0 0 0.20"/>
        <body name="head" pos="0 0 0.43">
          <geom name="neck" type="capsule" size="0.05" fromto="0 0 -0.05 0 0 0.06" mass="0.31"/>
          <geom name="head" type="sphere" size="0.10" pos="0.01 0 0.15" mass="4.20"/>
          <geom name="left_eye" class="ornament" type="sphere" size="0.012" pos="0.095 0.035 0.17"
                material="eye"/>
          <geom name="right_eye" class="ornament" type="sphere" size="0.012" pos="0.095 -0.035 0.17"
                material="eye"/>
          <geom name="nose" class="ornament" type="capsule" size="0.012"
                fromto="0.10 0 0.15 0.118 0 0.125"/>
          <camera name="egocentric" pos="0.11 0 0.16" xyaxes="0 -1 0 0 0 1" fovy="80"/>
          <site name="head_touch" type="sphere" size="0.11" pos="0.01 0 0.15"/>
        </body>

        <body name="left_upper_arm" pos="0 0.19 0.37">
          <joint name="left_shoulder_pitch" class="shoulder_pitch"/>
          <joint name="left_shoulder_roll" class="shoulder_roll" range="-0.35 2.5"/>
          <geom name="left_upper_arm" class="upper_arm" material="shirt"/>
          <site name="left_upper_arm_touch" class="upper_arm"/>
          <body name="left_forearm" pos="0 0 -0.28">
            <joint name="left_elbow" class="elbow"/>
            <geom name="left_forearm" class="forearm"/>
            <site name="left_forearm_touch" class="forearm"/>
            <body name="left_hand" pos="0 0 -0.27">
              <geom name="left_hand" class="hand"/>
              <site name="left_hand_touch" class="hand"/>
            </body>
          </body>
        </body>

        <body name="right_upper_arm" pos="0 -0.19 0.37">
          <joint name="right_shoulder_pitch" class="shoulder_pitch"/>
          <joint name="right_shoulder_roll" class="shoulder_roll" range="-2.5 0.35"/>
          <geom name="right_upper_arm" class="upper_arm" material="shirt"/>
          <site name="right_upper_arm_touch" class="upper_arm"/>
          <body name="right_forearm" pos="0 0 -0.28">
            <joint name="right_elbow" class="elbow"/>
            <geom name="right_forearm" class="forearm"/>
            <site name="right_forearm_touch" class="forearm"/>
            <body name="right_hand" pos="0 0 -0.27">
              <geom name="right_hand" class="hand"/>
              <site name="right_hand_touch" class="hand"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="left_hip_yaw" joint="left_hip_yaw" class="hip_yaw" ctrlrange="-0.70 0.78"/>
    <position name="left_hip_roll" joint="left_hip_roll" class="hip_roll" ctrlrange="-0.52 0.79"/>
    <position name="left_hip_pitch" joint="left_hip_pitch" class="hip_pitch" ctrlrange="-2.0 0.52"/>
    <position name="left_knee" joint="left_knee" class="knee" ctrlrange="0 2.44"/>
    <position name="left_ankle_pitch" joint="left_ankle_pitch" class="ankle_pitch" ctrlrange="-0.70 0.87"/>
    <position name="left_ankle_roll" joint="left_ankle_roll" class="ankle_roll" ctrlrange="-0.61 0.35"/>
    <position name="right_hip_yaw" joint="right_hip_yaw" class="hip_yaw" ctrlrange="-0.78 0.70"/>
    <position name="right_hip_roll" joint="right_hip_roll" class="hip_roll" ctrlrange="-0.79 0.52"/>
    <position name="right_hip_pitch" joint="right_hip_pitch" class="hip_pitch" ctrlrange="-2.0 0.52"/>
    <position name="right_knee" joint="right_knee" class="knee" ctrlrange="0 2.44"/>
    <position name="right_ankle_pitch" joint="right_ankle_pitch" class="ankle_pitch" ctrlrange="-0.70 0.87"/>
    <position name="right_ankle_roll" joint="right_ankle_roll" class="ankle_roll" ctrlrange="-0.35 0.61"/>
    <position name="waist_pitch" joint="waist_pitch" class="waist_pitch" ctrlrange="-0.52 0.96"/>
    <position name="waist_roll" joint="waist_roll" class="waist_roll" ctrlrange="-0.52 0.52"/>
    <position name="waist_yaw" joint="waist_yaw" class="waist_yaw" ctrlrange="-0.61 0.61"/>
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch" class="shoulder_pitch" ctrlrange="-2.53 0.96"/>
    <position name="left_shoulder_roll" joint="left_shoulder_roll" class="shoulder_roll" ctrlrange="-0.35 2.5"/>
    <position name="left_elbow" joint="left_elbow" class="elbow" ctrlrange="-2.53 0"/>
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch" class="shoulder_pitch" ctrlrange="-2.53 0.96"/>
    <position name="right_shoulder_roll" joint="right_shoulder_roll" class="shoulder_roll" ctrlrange="-2.5 0.35"/>
    <position name="right_elbow" joint="right_elbow" class="elbow" ctrlrange="-2.53 0"/>
  </actuator>

  <sensor>
    <touch name="left_foot_touch" site="left_foot"/>
    <touch name="right_foot_touch" site="right_foot"/>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <velocimeter name="velocimeter" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <touch name="torso_touch" site="torso_touch"/>
    <touch name="chest_touch" site="chest_touch"/>
    <touch name="head_touch" site="head_touch"/>
    <touch name="left_thigh_touch" site="left_thigh_touch"/>
    <touch name="right_thigh_touch" site="right_thigh_touch"/>
    <touch name="left_shin_touch" site="left_shin_touch"/>
    <touch name="right_shin_touch" site="right_shin_touch"/>
    <touch name="left_upper_arm_touch" site="left_upper_arm_touch"/>
    <touch name="right_upper_arm_touch" site="right_upper_arm_touch"/>
    <touch name="left_forearm_touch" site="left_forearm_touch"/>
    <touch name="right_forearm_touch" site="right_forearm_touch"/>
    <touch name="left_hand_touch" site="left_hand_touch"/>
    <touch name="right_hand_touch" site="right_hand_touch"/>
    <!-- Actuator torques, for the transition tensor's effort (sum of |torque| dt). -->
    <actuatorfrc name="left_hip_yaw_force" actuator="left_hip_yaw"/>
    <actuatorfrc name="left_hip_roll_force" actuator="left_hip_roll"/>
    <actuatorfrc name="left_hip_pitch_force" actuator="left_hip_pitch"/>
    <actuatorfrc name="left_knee_force" actuator="left_knee"/>
    <actuatorfrc name="left_ankle_pitch_force" actuator="left_ankle_pitch"/>
    <actuatorfrc name="left_ankle_roll_force" actuator="left_ankle_roll"/>
    <actuatorfrc name="right_hip_yaw_force" actuator="right_hip_yaw"/>
    <actuatorfrc name="right_hip_roll_force" actuator="right_hip_roll"/>
    <actuatorfrc name="right_hip_pitch_force" actuator="right_hip_pitch"/>
    <actuatorfrc name="right_knee_force" actuator="right_knee"/>
    <actuatorfrc name="right_ankle_pitch_force" actuator="right_ankle_pitch"/>
    <actuatorfrc name="right_ankle_roll_force" actuator="right_ankle_roll"/>
    <actuatorfrc name="waist_pitch_force" actuator="waist_pitch"/>
    <actuatorfrc name="waist_roll_force" actuator="waist_roll"/>
    <actuatorfrc name="waist_yaw_force" actuator="waist_yaw"/>
    <actuatorfrc name="left_shoulder_pitch_force" actuator="left_shoulder_pitch"/>
    <actuatorfrc name="left_shoulder_roll_force" actuator="left_shoulder_roll"/>
    <actuatorfrc name="left_elbow_force" actuator="left_elbow"/>
    <actuatorfrc name="right_shoulder_pitch_force" actuator="right_shoulder_pitch"/>
    <actuatorfrc name="right_shoulder_roll_force" actuator="right_shoulder_roll"/>
    <actuatorfrc name="right_elbow_force" actuator="right_elbow"/>
  </sensor>
</mujoco>
