<!--
  A Haru-like tabletop social robot head (robot only; see scene.xml for the mediation scene).

  Frame: the origin is the centre of the robot's foot on the table top; x points forward (towards
  the people), y to the robot's left, z up. Units: metres, degrees in this file (the compiler
  converts joint ranges to radians), kilograms.

  Five motors as on Haru (BASE yaw, NECK tilt, EYES_TILT, EYES_ROLL, EYES_STROKE) plus the two
  degrees of freedom of the pupils drawn on the eye screens, modelled as one body that slides in
  the screen plane and carries both pupils. Every actuator is a position servo whose control range
  is the joint range (inheritrange="1"). Maximum speeds, which the look-at controller respects,
  are the custom numerics "max_speed:<joint>" in SI units (rad/s, m/s).

  No joint ranges or speeds of the real robot are published: every value below is a plausible
  assumption, explained in README.md beside this file, and can be overridden from Python
  (haru_sim.robot.RobotConfig) without editing this file.
-->
<mujoco model="haru">
  <compiler angle="degree" autolimits="true"/>

  <custom>
    <!-- Maximum joint speeds (SI units). Degrees per second in the comments. -->
    <numeric name="max_speed:base_yaw" data="1.5708"/>          <!-- 90 deg/s -->
    <numeric name="max_speed:neck_tilt" data="1.0472"/>         <!-- 60 deg/s -->
    <numeric name="max_speed:eyes_tilt" data="2.0944"/>         <!-- 120 deg/s -->
    <numeric name="max_speed:eyes_roll" data="1.5708"/>         <!-- 90 deg/s -->
    <numeric name="max_speed:eyes_stroke" data="0.06"/>         <!-- 6 cm/s -->
    <numeric name="max_speed:pupil_horizontal" data="0.25"/>    <!-- ~480 deg/s of eye rotation -->
    <numeric name="max_speed:pupil_vertical" data="0.25"/>
    <!-- Distance from the virtual eye centre (site gaze_origin) to the screen plane: the gaze ray
         runs from that centre through the pupils, so a pupil offset u gives atan(u / depth). -->
    <numeric name="pupil_depth" data="0.03"/>
  </custom>

  <default>
    <default class="haru">
      <joint damping="0.02" frictionloss="0"/>
      <position inheritrange="1" dampratio="1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
        <default class="shell">
          <geom material="shell"/>
        </default>
        <default class="screen">
          <geom type="cylinder" material="screen" zaxis="1 0 0"/>
        </default>
        <default class="pupil">
          <geom type="cylinder" zaxis="1 0 0"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" density="0"/>
      </default>
      <default class="yaw">
        <joint type="hinge" axis="0 0 1" armature="0.02" range="-90 90"/>
        <position kp="40"/>
      </default>
      <default class="tilt">
        <!-- Positive tilt looks up. -->
        <joint type="hinge" axis="0 -1 0" armature="0.01"/>
        <position kp="25"/>
      </default>
      <default class="roll">
        <joint type="hinge" axis="1 0 0" armature="0.005" range="-20 20"/>
        <position kp="12"/>
      </default>
      <default class="stroke">
        <joint type="slide" axis="1 0 0" armature="0.2" range="0 0.03"/>
        <position kp="1500"/>
      </default>
      <default class="pupil_slide">
        <joint type="slide" armature="0.01" damping="0.1"/>
        <position kp="250"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell" rgba="0.93 0.93 0.95 1" specular="0.4" shininess="0.6"/>
    <material name="trim" rgba="0.75 0.76 0.8 1" specular="0.3"/>
    <material name="screen" rgba="0.03 0.04 0.06 1" specular="0.8" shininess="0.9"/>
    <material name="iris" rgba="0.25 0.75 1.0 1" emission="0.6"/>
    <material name="pupil" rgba="0.02 0.02 0.05 1" emission="0.2"/>
    <material name="glint" rgba="1 1 1 1" emission="1"/>
    <material name="mouth_led" rgba="1.0 0.35 0.3 1" emission="0.8"/>
  </asset>

  <worldbody>
    <body name="haru" childclass="haru">
      <inertial pos="0 0 0.01" mass="1.5" diaginertia="0.006 0.006 0.011"/>
      <geom name="foot" class="visual" type="cylinder" size="0.13 0.01" pos="0 0 0.01" material="trim"/>

      <body name="body" pos="0 0 0.02" gravcomp="1">
        <joint name="base_yaw" class="yaw"/>
        <inertial pos="0 0 0.04" mass="1.2" diaginertia="0.006 0.006 0.008"/>
        <!-- The white half-sphere body; its lower half is inside the foot and the table. -->
        <geom name="dome" class="shell" type="ellipsoid" size="0.12 0.12 0.10"/>
        <geom name="mouth" class="visual" type="box" size="0.004 0.03 0.006" pos="0.112 0 0.035"
              euler="0 -20 0" material="mouth_led"/>
        <geom name="dome_collision" class="collision" type="sphere" size="0.12"/>

        <body name="neck" pos="0 0 0.095" gravcomp="1">
          <joint name="neck_tilt" class="tilt" range="-20 25"/>
          <inertial pos="0 0 0.05" mass="0.25" diaginertia="0.0004 0.0004 0.0001"/>
          <!-- The T-shaped neck: a stem and a cross bar that holds the eye unit. -->
          <geom name="neck_stem" class="shell" type="capsule" fromto="0 0 0 0 0 0.085" size="0.016"/>
          <geom name="neck_bar" class="shell" type="capsule" fromto="0 -0.05 0.085 0 0.05 0.085" size="0.013"/>

          <body name="eye_unit" pos="0 0 0.115" gravcomp="1">
            <joint name="eyes_tilt" class="tilt" range="-20 25"/>
            <joint name="eyes_roll" class="roll"/>
            <joint name="eyes_stroke" class="stroke"/>
            <inertial pos="0 0 0" mass="0.45" diaginertia="0.0012 0.0004 0.0012"/>
            <!-- Two eye pods, each holding a round screen facing forward. -->
            <geom name="pod_left" class="shell" type="cylinder" size="0.045 0.03" pos="0 0.055 0" zaxis="1 0 0"/>
            <geom name="pod_right" class="shell" type="cylinder" size="0.045 0.03" pos="0 -0.055 0" zaxis="1 0 0"/>
            <geom name="bridge" class="shell" type="box" size="0.025 0.02 0.02"/>
            <geom name="screen_left" class="screen" size="0.036 0.001" pos="0.0305 0.055 0"/>
            <geom name="screen_right" class="screen" size="0.036 0.001" pos="0.0305 -0.055 0"/>
            <geom name="eye_unit_collision" class="collision" type="box" size="0.03 0.1 0.045"/>

            <!-- The virtual eye centre: the gaze ray starts here and passes through the pupils. -->
            <site name="gaze_origin" pos="0.002 0 0" size="0.004" group="4"/>
            <!-- The robot's camera, between the pods, fixed to the eye unit (what the robot sees). -->
            <camera name="eye" pos="0.035 0 0" xyaxes="0 -1 0 0 0 1" fovy="74"/>

            <body name="pupils" pos="0.032 0 0" gravcomp="1">
              <joint name="pupil_horizontal" class="pupil_slide" axis="0 1 0" range="-0.018 0.018"/>
              <joint name="pupil_vertical" class="pupil_slide" axis="0 0 1" range="-0.012 0.012"/>
              <inertial pos="0 0 0" mass="0.005" diaginertia="1e-6 1e-6 1e-6"/>
              <site name="pupil_centre" pos="0 0 0" size="0.003" group="4"/>
              <geom name="iris_left" class="pupil" size="0.013 0.0005" pos="0 0.055 0" material="iris"/>
              <geom name="iris_right" class="pupil" size="0.013 0.0005" pos="0 -0.055 0" material="iris"/>
              <geom name="pupil_left" class="pupil" size="0.007 0.0005" pos="0.0008 0.055 0" material="pupil"/>
              <geom name="pupil_right" class="pupil" size="0.007 0.0005" pos="0.0008 -0.055 0" material="pupil"/>
              <geom name="glint_left" class="pupil" size="0.0025 0.0005" pos="0.0014 0.059 0.004" material="glint"/>
              <geom name="glint_right" class="pupil" size="0.0025 0.0005" pos="0.0014 -0.051 0.004" material="glint"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="base_yaw" class="yaw" joint="base_yaw"/>
    <position name="neck_tilt" class="tilt" joint="neck_tilt"/>
    <position name="eyes_tilt" class="tilt" joint="eyes_tilt"/>
    <position name="eyes_roll" class="roll" joint="eyes_roll"/>
    <position name="eyes_stroke" class="stroke" joint="eyes_stroke"/>
    <position name="pupil_horizontal" class="pupil_slide" joint="pupil_horizontal"/>
    <position name="pupil_vertical" class="pupil_slide" joint="pupil_vertical"/>
  </actuator>

  <keyframe>
    <!-- Looking straight ahead, eyes centred, eye unit retracted. -->
    <key name="home" qpos="0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
