<!--
  The mediation scene: the Haru-like robot (haru.xml) at the head of a table, speaker A seated on
  its left and speaker B on its right, each about 0.9 m away and 80 degrees apart as seen from the
  robot.

  The world origin is the robot's foot on the table top (the floor is 0.75 m below). The people
  are mocap bodies (torso, head, jaw), so they add no joints: the recording drives them through
  haru_sim.robot.Person (jaw from speech, nods on backchannels, head turned to whom they address).
  Contacts are disabled: nothing here touches anything, and it keeps a physics step cheap.

  Cameras: "eye" (in the robot's eye unit, defined in haru.xml), "scene" (robot and both people),
  "person_a/front" and "person_b/front" (one frontal camera per person, tracking the head), and
  "robot" (a close-up of the robot).
-->
<mujoco model="haru mediation scene">
  <include file="haru.xml"/>

  <compiler angle="degree"/>
  <option timestep="0.002" integrator="implicitfast">
    <flag contact="disable"/>
  </option>
  <statistic center="0.45 0 0.2" extent="1.2"/>

  <visual>
    <global offwidth="1920" offheight="1080" fovy="45" azimuth="180" elevation="-20"/>
    <!-- No shadows and no multisampling: software rendering stays fast enough for video.
         SceneRenderer(multisamples=4) smooths edges for pictures. -->
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <rgba haze="0.8 0.85 0.9 1"/>
  </visual>

  <default>
    <default class="person">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
      <default class="skin_a"><geom material="skin_a"/></default>
      <default class="skin_b"><geom material="skin_b"/></default>
    </default>
  </default>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.85 0.88 0.92" rgb2="0.55 0.6 0.68" width="64" height="64"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.62 0.6 0.57" rgb2="0.55 0.53 0.5" width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="6 6"/>
    <material name="table" rgba="0.55 0.38 0.24 1" specular="0.2"/>
    <material name="wall" rgba="0.86 0.84 0.8 1"/>
    <material name="skin_a" rgba="0.87 0.69 0.58 1"/>
    <material name="skin_b" rgba="0.62 0.45 0.34 1"/>
    <material name="hair_a" rgba="0.25 0.17 0.1 1"/>
    <material name="hair_b" rgba="0.08 0.07 0.07 1"/>
    <material name="shirt_a" rgba="0.2 0.45 0.7 1"/>
    <material name="shirt_b" rgba="0.72 0.3 0.25 1"/>
    <material name="eye_white" rgba="0.97 0.97 0.97 1"/>
    <material name="eye_dark" rgba="0.08 0.06 0.05 1"/>
    <material name="lip" rgba="0.7 0.35 0.35 1"/>
    <material name="mouth_inside" rgba="0.2 0.03 0.05 1"/>
    <material name="teeth" rgba="0.95 0.93 0.88 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.4 0.6 2.0" dir="0 -0.3 -1" diffuse="0.55 0.55 0.55" castshadow="false"/>
    <light name="fill" pos="1.6 -0.8 1.6" dir="-0.7 0.4 -0.6" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="4 4 0.05" material="floor" contype="0" conaffinity="0"/>
    <geom name="back_wall" type="box" pos="-1.2 0 0.5" size="0.02 3 1.3" material="wall" contype="0" conaffinity="0"/>

    <body name="table" pos="0.65 0 -0.02">
      <geom name="table_top" type="box" size="0.8 0.42 0.02" material="table" contype="0" conaffinity="0"/>
      <geom name="table_leg1" type="box" pos="0.72 0.36 -0.365" size="0.03 0.03 0.345" material="table" contype="0" conaffinity="0"/>
      <geom name="table_leg2" type="box" pos="0.72 -0.36 -0.365" size="0.03 0.03 0.345" material="table" contype="0" conaffinity="0"/>
      <geom name="table_leg3" type="box" pos="-0.72 0.36 -0.365" size="0.03 0.03 0.345" material="table" contype="0" conaffinity="0"/>
      <geom name="table_leg4" type="box" pos="-0.72 -0.36 -0.365" size="0.03 0.03 0.345" material="table" contype="0" conaffinity="0"/>
    </body>

    <!-- Speaker A, on the robot's left: head 0.9 m away at +40 degrees azimuth, facing across the
         table, turned slightly towards the robot (rest yaw -112.5 degrees). Positions here are
         the rest pose; haru_sim.robot.Person moves the mocap bodies from it. -->
    <body name="person_a/torso" mocap="true" pos="0.7394 0.6986 0.06" euler="0 0 -112.5">
      <geom name="person_a/chest" class="person" type="capsule" fromto="0 -0.14 0.2 0 0.14 0.2" size="0.08" material="shirt_a"/>
      <geom name="person_a/belly" class="person" type="box" pos="0 0 0.02" size="0.09 0.14 0.16" material="shirt_a"/>
      <geom name="person_a/neck" class="skin_a" type="capsule" fromto="0 0 0.24 0 0 0.33" size="0.035"/>
      <geom name="person_a/arm_l" class="person" type="capsule" fromto="0 0.2 0.2 0.16 0.22 -0.02" size="0.04" material="shirt_a"/>
      <geom name="person_a/arm_r" class="person" type="capsule" fromto="0 -0.2 0.2 0.16 -0.22 -0.02" size="0.04" material="shirt_a"/>
    </body>
    <body name="person_a/head" mocap="true" pos="0.6894 0.5785 0.42" euler="0 0 -112.5">
      <geom name="person_a/skull" class="skin_a" type="ellipsoid" size="0.085 0.075 0.1"/>
      <geom name="person_a/hair" class="person" type="ellipsoid" size="0.088 0.08 0.07" pos="-0.012 0 0.04" material="hair_a"/>
      <geom name="person_a/nose" class="skin_a" type="capsule" fromto="0.075 0 0.01 0.095 0 -0.015" size="0.012"/>
      <geom name="person_a/ear_l" class="skin_a" type="ellipsoid" size="0.012 0.01 0.022" pos="-0.005 0.075 0.0"/>
      <geom name="person_a/ear_r" class="skin_a" type="ellipsoid" size="0.012 0.01 0.022" pos="-0.005 -0.075 0.0"/>
      <geom name="person_a/eye_l" class="person" type="sphere" size="0.014" pos="0.068 0.03 0.02" material="eye_white"/>
      <geom name="person_a/eye_r" class="person" type="sphere" size="0.014" pos="0.068 -0.03 0.02" material="eye_white"/>
      <geom name="person_a/iris_l" class="person" type="sphere" size="0.007" pos="0.08 0.03 0.02" material="eye_dark"/>
      <geom name="person_a/iris_r" class="person" type="sphere" size="0.007" pos="0.08 -0.03 0.02" material="eye_dark"/>
      <geom name="person_a/brow_l" class="person" type="capsule" fromto="0.078 0.045 0.043 0.078 0.016 0.045" size="0.004" material="hair_a"/>
      <geom name="person_a/brow_r" class="person" type="capsule" fromto="0.078 -0.045 0.043 0.078 -0.016 0.045" size="0.004" material="hair_a"/>
      <geom name="person_a/upper_lip" class="person" type="capsule" fromto="0.075 -0.022 -0.042 0.075 0.022 -0.042" size="0.006" material="lip"/>
      <geom name="person_a/mouth_inside" class="person" type="box" size="0.01 0.02 0.018" pos="0.064 0 -0.06" material="mouth_inside"/>
      <geom name="person_a/teeth" class="person" type="box" size="0.004 0.016 0.004" pos="0.073 0 -0.049" material="teeth"/>
      <!-- The centre of the face, the point gaze is scored against. -->
      <site name="person_a/face" pos="0.085 0 0.0" size="0.008" group="4"/>
    </body>
    <!-- The jaw's frame is its hinge axis, under the ears; Person rotates it about its y axis. -->
    <body name="person_a/jaw" mocap="true" pos="0.6894 0.5785 0.395" euler="0 0 -112.5">
      <geom name="person_a/chin" class="skin_a" type="ellipsoid" size="0.07 0.06 0.04" pos="0.018 0 -0.045"/>
      <geom name="person_a/lower_lip" class="person" type="capsule" fromto="0.073 -0.02 -0.03 0.073 0.02 -0.03" size="0.006" material="lip"/>
    </body>
    <camera name="person_a/front" mode="targetbody" target="person_a/head" pos="0.4598 0.0242 0.44" fovy="28"/>

    <!-- Speaker B, on the robot's right (mirror image of A). -->
    <body name="person_b/torso" mocap="true" pos="0.7394 -0.6986 0.06" euler="0 0 112.5">
      <geom name="person_b/chest" class="person" type="capsule" fromto="0 -0.14 0.2 0 0.14 0.2" size="0.08" material="shirt_b"/>
      <geom name="person_b/belly" class="person" type="box" pos="0 0 0.02" size="0.09 0.14 0.16" material="shirt_b"/>
      <geom name="person_b/neck" class="skin_b" type="capsule" fromto="0 0 0.24 0 0 0.33" size="0.035"/>
      <geom name="person_b/arm_l" class="person" type="capsule" fromto="0 0.2 0.2 0.16 0.22 -0.02" size="0.04" material="shirt_b"/>
      <geom name="person_b/arm_r" class="person" type="capsule" fromto="0 -0.2 0.2 0.16 -0.22 -0.02" size="0.04" material="shirt_b"/>
    </body>
    <body name="person_b/head" mocap="true" pos="0.6894 -0.5785 0.42" euler="0 0 112.5">
      <geom name="person_b/skull" class="skin_b" type="ellipsoid" size="0.085 0.075 0.1"/>
      <geom name="person_b/hair" class="person" type="ellipsoid" size="0.087 0.078 0.055" pos="-0.01 0 0.055" material="hair_b"/>
      <geom name="person_b/nose" class="skin_b" type="capsule" fromto="0.075 0 0.01 0.095 0 -0.015" size="0.013"/>
      <geom name="person_b/ear_l" class="skin_b" type="ellipsoid" size="0.012 0.01 0.022" pos="-0.005 0.075 0.0"/>
      <geom name="person_b/ear_r" class="skin_b" type="ellipsoid" size="0.012 0.01 0.022" pos="-0.005 -0.075 0.0"/>
      <geom name="person_b/eye_l" class="person" type="sphere" size="0.014" pos="0.068 0.03 0.02" material="eye_white"/>
      <geom name="person_b/eye_r" class="person" type="sphere" size="0.014" pos="0.068 -0.03 0.02" material="eye_white"/>
      <geom name="person_b/iris_l" class="person" type="sphere" size="0.007" pos="0.08 0.03 0.02" material="eye_dark"/>
      <geom name="person_b/iris_r" class="person" type="sphere" size="0.007" pos="0.08 -0.03 0.02" material="eye_dark"/>
      <geom name="person_b/brow_l" class="person" type="capsule" fromto="0.078 0.045 0.043 0.078 0.016 0.045" size="0.004" material="hair_b"/>
      <geom name="person_b/brow_r" class="person" type="capsule" fromto="0.078 -0.045 0.043 0.078 -0.016 0.045" size="0.004" material="hair_b"/>
      <geom name="person_b/upper_lip" class="person" type="capsule" fromto="0.075 -0.022 -0.042 0.075 0.022 -0.042" size="0.006" material="lip"/>
      <geom name="person_b/mouth_inside" class="person" type="box" size="0.01 0.02 0.018" pos="0.064 0 -0.06" material="mouth_inside"/>
      <geom name="person_b/teeth" class="person" type="box" size="0.004 0.016 0.004" pos="0.073 0 -0.049" material="teeth"/>
      <site name="person_b/face" pos="0.085 0 0.0" size="0.008" group="4"/>
    </body>
    <body name="person_b/jaw" mocap="true" pos="0.6894 -0.5785 0.395" euler="0 0 112.5">
      <geom name="person_b/chin" class="skin_b" type="ellipsoid" size="0.07 0.06 0.04" pos="0.018 0 -0.045"/>
      <geom name="person_b/lower_lip" class="person" type="capsule" fromto="0.073 -0.02 -0.03 0.073 0.02 -0.03" size="0.006" material="lip"/>
    </body>
    <camera name="person_b/front" mode="targetbody" target="person_b/head" pos="0.4598 -0.0242 0.44" fovy="28"/>

    <!-- A close-up of the robot, for pictures of it. -->
    <camera name="robot" mode="targetbody" target="neck" pos="0.5 0.22 0.26" fovy="40"/>
    <!-- Robot and both people, from the far end of the table. -->
    <camera name="scene" pos="1.6 0 0.5" xyaxes="0 1 0 -0.24 0 0.97" fovy="52"/>
  </worldbody>
</mujoco>
