<mujoco model="etsc_humanoid">
  <!-- The paper's 22-joint humanoid (Fig. 1, Table 1). Single source for MuJoCo and pinocchio.
       Masses, inertias and link lengths come from assets/humanoid_params.json (Table 1),
       and tests/test_model.py checks this file against that table. Units: m, kg, kg m^2, rad, N m. -->
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- Hard contacts (solref time constant 5 ms = 5 timesteps): the feet sink 0.08 mm standing. -->
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler" cone="pyramidal"/>
  <size memory="4M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024"/>
  </visual>
  <default>
    <joint damping="0" armature="0" frictionloss="0" limited="true"/>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1" group="1"/>
    <motor ctrllimited="true"/>
    <default class="contact_point">
      <geom type="sphere" size="0.005" contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" solref="0.005 1" rgba="0.9 0.2 0.2 1" group="3"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.35 0.4 0.45" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" material="grid" contype="1" conaffinity="1" condim="3" friction="1.0 0.005 0.0001" solref="0.005 1" group="0"/>
    <body name="pelvis" pos="0 0 0.75">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="5" diaginertia="0.0135 0.0135 0.0083"/>
      <geom name="pelvis_geom" type="box" size="0.06 0.07 0.03"/>
      <camera name="track" mode="trackcom" pos="1.8 -1.8 0.4" xyaxes="0.7071 0.7071 0 -0.2 0.2 0.96"/>

      <body name="left_hip_yaw_link" pos="0 0.05 0">
        <joint name="left_hip_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 -0.03" mass="0.5" diaginertia="0.0004625 0.0004625 0.000625"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.06" size="0.025"/>
        <body name="left_hip_roll_link" pos="0 0 -0.06">
          <joint name="left_hip_roll" axis="1 0 0" range="-0.6 0.6"/>
          <inertial pos="0 0 -0.05" mass="0.5" diaginertia="0.0007292 0.0007292 0.000625"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.025"/>
          <body name="left_thigh" pos="0 0 -0.1">
            <joint name="left_hip_pitch" axis="0 1 0" range="-1.8 0.8"/>
            <inertial pos="0 0 -0.1" mass="1.5" diaginertia="0.0059 0.0059 0.0019"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.025"/>
            <body name="left_shank" pos="0 0 -0.2">
              <joint name="left_knee" axis="0 1 0" range="0 2.4"/>
              <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.0122 0.0122 0.0019"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.025"/>
              <body name="left_ankle_link" pos="0 0 -0.3">
                <joint name="left_ankle_pitch" axis="0 1 0" range="-1 1"/>
                <inertial pos="0 0 -0.035" mass="0.25" diaginertia="0.0002583 0.0002583 0.0003125"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.07" size="0.025"/>
                <body name="left_foot" pos="0 0 -0.07">
                  <joint name="left_ankle_roll" axis="1 0 0" range="-0.6 0.6"/>
                  <inertial pos="0 0 -0.015" mass="0.75" diaginertia="0.0006813 0.004 0.0045"/>
                  <geom name="left_foot_geom" type="box" pos="0.02 0 -0.015" size="0.08 0.04 0.015" rgba="0.4 0.4 0.45 1"/>
                  <site name="left_sole" pos="0.02 0 -0.03" size="0.01"/>
                  <geom name="left_foot_front_left" class="contact_point" pos="0.1 0.04 -0.025"/>
                  <geom name="left_foot_front_right" class="contact_point" pos="0.1 -0.04 -0.025"/>
                  <geom name="left_foot_back_left" class="contact_point" pos="-0.06 0.04 -0.025"/>
                  <geom name="left_foot_back_right" class="contact_point" pos="-0.06 -0.04 -0.025"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_yaw_link" pos="0 -0.05 0">
        <joint name="right_hip_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 -0.03" mass="0.5" diaginertia="0.0004625 0.0004625 0.000625"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.06" size="0.025"/>
        <body name="right_hip_roll_link" pos="0 0 -0.06">
          <joint name="right_hip_roll" axis="1 0 0" range="-0.6 0.6"/>
          <inertial pos="0 0 -0.05" mass="0.5" diaginertia="0.0007292 0.0007292 0.000625"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.025"/>
          <body name="right_thigh" pos="0 0 -0.1">
            <joint name="right_hip_pitch" axis="0 1 0" range="-1.8 0.8"/>
            <inertial pos="0 0 -0.1" mass="1.5" diaginertia="0.0059 0.0059 0.0019"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.025"/>
            <body name="right_shank" pos="0 0 -0.2">
              <joint name="right_knee" axis="0 1 0" range="0 2.4"/>
              <inertial pos="0 0 -0.15" mass="1.5" diaginertia="0.0122 0.0122 0.0019"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.025"/>
              <body name="right_ankle_link" pos="0 0 -0.3">
                <joint name="right_ankle_pitch" axis="0 1 0" range="-1 1"/>
                <inertial pos="0 0 -0.035" mass="0.25" diaginertia="0.0002583 0.0002583 0.0003125"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.07" size="0.025"/>
                <body name="right_foot" pos="0 0 -0.07">
                  <joint name="right_ankle_roll" axis="1 0 0" range="-0.6 0.6"/>
                  <inertial pos="0 0 -0.015" mass="0.75" diaginertia="0.0006813 0.004 0.0045"/>
                  <geom name="right_foot_geom" type="box" pos="0.02 0 -0.015" size="0.08 0.04 0.015" rgba="0.4 0.4 0.45 1"/>
                  <site name="right_sole" pos="0.02 0 -0.03" size="0.01"/>
                  <geom name="right_foot_front_left" class="contact_point" pos="0.1 0.04 -0.025"/>
                  <geom name="right_foot_front_right" class="contact_point" pos="0.1 -0.04 -0.025"/>
                  <geom name="right_foot_back_left" class="contact_point" pos="-0.06 0.04 -0.025"/>
                  <geom name="right_foot_back_right" class="contact_point" pos="-0.06 -0.04 -0.025"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist" pos="0 0 0">
        <inertial pos="0 0 0.05" mass="5" diaginertia="0.0155 0.0155 0.0085"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.04"/>
      </body>
      <body name="spine_link" pos="0 0 0.1">
        <joint name="spine_yaw" axis="0 0 1" range="-0.8 0.8"/>
        <inertial pos="0 0 0.05" mass="5" diaginertia="0.0083 0.0083 0.0083"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.04"/>
        <body name="chest" pos="0 0 0.1">
          <joint name="spine_pitch" axis="0 1 0" range="-0.6 0.6"/>
          <inertial pos="0 0 0.125" mass="15" diaginertia="0.145 0.2405 0.125"/>
          <geom name="chest_geom" type="box" pos="0 0 0.125" size="0.07 0.13 0.125" rgba="0.3 0.5 0.8 1"/>
          <body name="left_shoulder_link" pos="0 0.16 0.22">
            <joint name="left_shoulder_pitch" axis="0 1 0" range="-2.5 2.5"/>
            <inertial pos="0 0.04 0" mass="0.5" diaginertia="0.0003792 0.000225 0.0003792"/>
            <geom type="capsule" fromto="0 0 0 0 0.08 0" size="0.02"/>
            <body name="left_shoulder_roll_link" pos="0 0.08 0">
              <joint name="left_shoulder_roll" axis="1 0 0" range="-0.5 2.5"/>
              <inertial pos="0 0 -0.05" mass="0.5" diaginertia="0.0005292 0.0005292 0.000225"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.02"/>
              <body name="left_upper_arm" pos="0 0 -0.1">
                <joint name="left_shoulder_yaw" axis="0 0 1" range="-1.5 1.5"/>
                <inertial pos="0 0 -0.1" mass="1" diaginertia="0.0036 0.0036 0.00045"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
                <body name="left_forearm" pos="0 0 -0.2">
                  <joint name="left_elbow" axis="0 1 0" range="-2.4 0"/>
                  <inertial pos="0 0 -0.1" mass="1" diaginertia="0.0036 0.0036 0.00045"/>
                  <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
                  <site name="left_hand" pos="0 0 -0.2" size="0.015"/>
                </body>
              </body>
            </body>
          </body>
          <body name="right_shoulder_link" pos="0 -0.16 0.22">
            <joint name="right_shoulder_pitch" axis="0 1 0" range="-2.5 2.5"/>
            <inertial pos="0 -0.04 0" mass="0.5" diaginertia="0.0003792 0.000225 0.0003792"/>
            <geom type="capsule" fromto="0 0 0 0 -0.08 0" size="0.02"/>
            <body name="right_shoulder_roll_link" pos="0 -0.08 0">
              <joint name="right_shoulder_roll" axis="1 0 0" range="-2.5 0.5"/>
              <inertial pos="0 0 -0.05" mass="0.5" diaginertia="0.0005292 0.0005292 0.000225"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.02"/>
              <body name="right_upper_arm" pos="0 0 -0.1">
                <joint name="right_shoulder_yaw" axis="0 0 1" range="-1.5 1.5"/>
                <inertial pos="0 0 -0.1" mass="1" diaginertia="0.0036 0.0036 0.00045"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
                <body name="right_forearm" pos="0 0 -0.2">
                  <joint name="right_elbow" axis="0 1 0" range="-2.4 0"/>
                  <inertial pos="0 0 -0.1" mass="1" diaginertia="0.0036 0.0036 0.00045"/>
                  <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
                  <site name="right_hand" pos="0 0 -0.2" size="0.015"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="left_hip_yaw" joint="left_hip_yaw" gear="1" ctrlrange="-100 100"/>
    <motor name="left_hip_roll" joint="left_hip_roll" gear="1" ctrlrange="-150 150"/>
    <motor name="left_hip_pitch" joint="left_hip_pitch" gear="1" ctrlrange="-150 150"/>
    <motor name="left_knee" joint="left_knee" gear="1" ctrlrange="-150 150"/>
    <motor name="left_ankle_pitch" joint="left_ankle_pitch" gear="1" ctrlrange="-100 100"/>
    <motor name="left_ankle_roll" joint="left_ankle_roll" gear="1" ctrlrange="-100 100"/>
    <motor name="right_hip_yaw" joint="right_hip_yaw" gear="1" ctrlrange="-100 100"/>
    <motor name="right_hip_roll" joint="right_hip_roll" gear="1" ctrlrange="-150 150"/>
    <motor name="right_hip_pitch" joint="right_hip_pitch" gear="1" ctrlrange="-150 150"/>
    <motor name="right_knee" joint="right_knee" gear="1" ctrlrange="-150 150"/>
    <motor name="right_ankle_pitch" joint="right_ankle_pitch" gear="1" ctrlrange="-100 100"/>
    <motor name="right_ankle_roll" joint="right_ankle_roll" gear="1" ctrlrange="-100 100"/>
    <motor name="spine_yaw" joint="spine_yaw" gear="1" ctrlrange="-150 150"/>
    <motor name="spine_pitch" joint="spine_pitch" gear="1" ctrlrange="-150 150"/>
    <motor name="left_shoulder_pitch" joint="left_shoulder_pitch" gear="1" ctrlrange="-60 60"/>
    <motor name="left_shoulder_roll" joint="left_shoulder_roll" gear="1" ctrlrange="-60 60"/>
    <motor name="left_shoulder_yaw" joint="left_shoulder_yaw" gear="1" ctrlrange="-60 60"/>
    <motor name="left_elbow" joint="left_elbow" gear="1" ctrlrange="-60 60"/>
    <motor name="right_shoulder_pitch" joint="right_shoulder_pitch" gear="1" ctrlrange="-60 60"/>
    <motor name="right_shoulder_roll" joint="right_shoulder_roll" gear="1" ctrlrange="-60 60"/>
    <motor name="right_shoulder_yaw" joint="right_shoulder_yaw" gear="1" ctrlrange="-60 60"/>
    <motor name="right_elbow" joint="right_elbow" gear="1" ctrlrange="-60 60"/>
  </actuator>
</mujoco>
