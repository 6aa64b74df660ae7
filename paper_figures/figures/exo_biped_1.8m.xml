<mujoco model="exo_biped_1.800m">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <joint armature="0.05" damping="1.0"/>
  </default>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
    <global offwidth="1920" offheight="1080"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.7 0.72 0.75"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.9 0.93 0.97" rgb2="0.6 0.7 0.8"
             width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0"
          condim="4" friction="1 0.02 0.0001"/>
    <body name="torso" pos="0 0 1.246">
      <freejoint name="root"/>
      <geom name="torso" type="box" size="0.089999999999999997 0.17999999999999999 0.35999999999999999" pos="0 0 0" mass="50.850000000000001" rgba="0.87 0.72 0.62 1" contype="8" conaffinity="1" />
      <site name="torso_center" pos="0 0 0" size="0.02" rgba="0 0 1 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <body name="backpack" pos="-0.10000000000000001 0 0">
        <geom name="backpack" type="box" size="0.050000000000000003 0.17999999999999999 0.089999999999999997" pos="0 0 0" mass="5" rgba="0.15 0.2 0.3 1" contype="8" conaffinity="1" />
      </body>
      
    <body name="left_hip_z_link" pos="0 0.089999999999999997 -0.35999999999999999">
      <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="left_hip_z" type="hinge" axis="0 0 -1" range="-0.78539816339744828 0.78539816339744828" actuatorfrcrange="-200.0 200.0"/>
      <body name="left_hip_y_link">
        <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="left_hip_y" type="hinge" axis="0 -1 0" range="-0.52359877559829882 2.0943951023931953" actuatorfrcrange="-200.0 200.0"/>
        <body name="left_thigh">
          <joint name="left_hip_x" type="hinge" axis="1 0 0" range="-0.52359877559829882 0.78539816339744828" actuatorfrcrange="-200.0 200.0"/>
          <geom name="left_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 -0.2205" mass="7.5" rgba="0.87 0.72 0.62 1" contype="2" conaffinity="5" />
          <body name="left_exo_thigh" pos="0.050000000000000003 0 -0.2205">
            <geom name="left_exo_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="2" conaffinity="5" />
          </body>
          <body name="left_shank" pos="0 0 -0.441">
            <joint name="left_knee" type="hinge" axis="0 1 0" range="0 2.3561944901923448" actuatorfrcrange="-200.0 200.0"/>
            <geom name="left_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 -0.20699999999999999" mass="4.4874999999999998" rgba="0.87 0.72 0.62 1" contype="2" conaffinity="5" />
            <body name="left_exo_shank" pos="0.050000000000000003 0 -0.20699999999999999">
              <geom name="left_exo_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="2" conaffinity="5" />
            </body>
            <body name="left_ankle_y_link" pos="0 0 -0.41399999999999998">
              <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="left_ankle_y" type="hinge" axis="0 -1 0" range="-0.87266462599716477 0.3490658503988659" actuatorfrcrange="-150.0 150.0"/>
              <body name="left_foot">
                <joint name="left_ankle_x" type="hinge" axis="-1 0 0" range="-0.26179938779914941 0.6108652381980153" actuatorfrcrange="-150.0 150.0"/>
                <geom name="left_foot" type="box" size="0.085000000000000006 0.055 0.014999999999999999" pos="0.042500000000000003 0 -0.014999999999999999" mass="1.5" rgba="0.87 0.72 0.62 1" contype="2" conaffinity="5" condim="4" friction="1 0.02 0.0001"/>
                <site name="left_sole" pos="0.042500000000000003 0 -0.029999999999999999" size="0.01" rgba="1 0 0 1"/>
                <site name="left_sole_pad" type="box" pos="0.042500000000000003 0 -0.029999999999999999"
                      size="0.093500000000000014 0.060500000000000005 0.01" rgba="0 0 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
      
    <body name="right_hip_z_link" pos="0 -0.089999999999999997 -0.35999999999999999">
      <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="right_hip_z" type="hinge" axis="-0 0 1" range="-0.78539816339744828 0.78539816339744828" actuatorfrcrange="-200.0 200.0"/>
      <body name="right_hip_y_link">
        <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="right_hip_y" type="hinge" axis="-0 -1 -0" range="-0.52359877559829882 2.0943951023931953" actuatorfrcrange="-200.0 200.0"/>
        <body name="right_thigh">
          <joint name="right_hip_x" type="hinge" axis="-1 0 -0" range="-0.52359877559829882 0.78539816339744828" actuatorfrcrange="-200.0 200.0"/>
          <geom name="right_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 -0.2205" mass="7.5" rgba="0.87 0.72 0.62 1" contype="4" conaffinity="3" />
          <body name="right_exo_thigh" pos="0.050000000000000003 0 -0.2205">
            <geom name="right_exo_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="4" conaffinity="3" />
          </body>
          <body name="right_shank" pos="0 0 -0.441">
            <joint name="right_knee" type="hinge" axis="-0 1 -0" range="0 2.3561944901923448" actuatorfrcrange="-200.0 200.0"/>
            <geom name="right_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 -0.20699999999999999" mass="4.4874999999999998" rgba="0.87 0.72 0.62 1" contype="4" conaffinity="3" />
            <body name="right_exo_shank" pos="0.050000000000000003 0 -0.20699999999999999">
              <geom name="right_exo_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="4" conaffinity="3" />
            </body>
            <body name="right_ankle_y_link" pos="0 0 -0.41399999999999998">
              <inertial pos="0 0 0" mass="0.001" diaginertia="9.9999999999999995e-07 9.9999999999999995e-07 9.9999999999999995e-07"/><joint name="right_ankle_y" type="hinge" axis="-0 -1 -0" range="-0.87266462599716477 0.3490658503988659" actuatorfrcrange="-150.0 150.0"/>
              <body name="right_foot">
                <joint name="right_ankle_x" type="hinge" axis="1 0 -0" range="-0.26179938779914941 0.6108652381980153" actuatorfrcrange="-150.0 150.0"/>
                <geom name="right_foot" type="box" size="0.085000000000000006 0.055 0.014999999999999999" pos="0.042500000000000003 0 -0.014999999999999999" mass="1.5" rgba="0.87 0.72 0.62 1" contype="4" conaffinity="3" condim="4" friction="1 0.02 0.0001"/>
                <site name="right_sole" pos="0.042500000000000003 0 -0.029999999999999999" size="0.01" rgba="1 0 0 1"/>
                <site name="right_sole_pad" type="box" pos="0.042500000000000003 0 -0.029999999999999999"
                      size="0.093500000000000014 0.060500000000000005 0.01" rgba="0 0 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    </body>
  </worldbody>
  <actuator>
    <position name="left_hip_z_pos" joint="left_hip_z" kp="600.0" ctrlrange="-0.78539816339744828 0.78539816339744828"/>
    <velocity name="left_hip_z_vel" joint="left_hip_z" kv="30.0" ctrlrange="-20 20"/>
    <motor name="left_hip_z_tau" joint="left_hip_z" ctrlrange="-200.0 200.0"/>
    <position name="left_hip_y_pos" joint="left_hip_y" kp="1000.0" ctrlrange="-0.52359877559829882 2.0943951023931953"/>
    <velocity name="left_hip_y_vel" joint="left_hip_y" kv="50.0" ctrlrange="-20 20"/>
    <motor name="left_hip_y_tau" joint="left_hip_y" ctrlrange="-200.0 200.0"/>
    <position name="left_hip_x_pos" joint="left_hip_x" kp="1000.0" ctrlrange="-0.52359877559829882 0.78539816339744828"/>
    <velocity name="left_hip_x_vel" joint="left_hip_x" kv="50.0" ctrlrange="-20 20"/>
    <motor name="left_hip_x_tau" joint="left_hip_x" ctrlrange="-200.0 200.0"/>
    <position name="left_knee_pos" joint="left_knee" kp="1000.0" ctrlrange="0 2.3561944901923448"/>
    <velocity name="left_knee_vel" joint="left_knee" kv="50.0" ctrlrange="-20 20"/>
    <motor name="left_knee_tau" joint="left_knee" ctrlrange="-200.0 200.0"/>
    <position name="left_ankle_y_pos" joint="left_ankle_y" kp="400.0" ctrlrange="-0.87266462599716477 0.3490658503988659"/>
    <velocity name="left_ankle_y_vel" joint="left_ankle_y" kv="20.0" ctrlrange="-20 20"/>
    <motor name="left_ankle_y_tau" joint="left_ankle_y" ctrlrange="-150.0 150.0"/>
    <position name="left_ankle_x_pos" joint="left_ankle_x" kp="400.0" ctrlrange="-0.26179938779914941 0.6108652381980153"/>
    <velocity name="left_ankle_x_vel" joint="left_ankle_x" kv="20.0" ctrlrange="-20 20"/>
    <motor name="left_ankle_x_tau" joint="left_ankle_x" ctrlrange="-150.0 150.0"/>
    <position name="right_hip_z_pos" joint="right_hip_z" kp="600.0" ctrlrange="-0.78539816339744828 0.78539816339744828"/>
    <velocity name="right_hip_z_vel" joint="right_hip_z" kv="30.0" ctrlrange="-20 20"/>
    <motor name="right_hip_z_tau" joint="right_hip_z" ctrlrange="-200.0 200.0"/>
    <position name="right_hip_y_pos" joint="right_hip_y" kp="1000.0" ctrlrange="-0.52359877559829882 2.0943951023931953"/>
    <velocity name="right_hip_y_vel" joint="right_hip_y" kv="50.0" ctrlrange="-20 20"/>
    <motor name="right_hip_y_tau" joint="right_hip_y" ctrlrange="-200.0 200.0"/>
    <position name="right_hip_x_pos" joint="right_hip_x" kp="1000.0" ctrlrange="-0.52359877559829882 0.78539816339744828"/>
    <velocity name="right_hip_x_vel" joint="right_hip_x" kv="50.0" ctrlrange="-20 20"/>
    <motor name="right_hip_x_tau" joint="right_hip_x" ctrlrange="-200.0 200.0"/>
    <position name="right_knee_pos" joint="right_knee" kp="1000.0" ctrlrange="0 2.3561944901923448"/>
    <velocity name="right_knee_vel" joint="right_knee" kv="50.0" ctrlrange="-20 20"/>
    <motor name="right_knee_tau" joint="right_knee" ctrlrange="-200.0 200.0"/>
    <position name="right_ankle_y_pos" joint="right_ankle_y" kp="400.0" ctrlrange="-0.87266462599716477 0.3490658503988659"/>
    <velocity name="right_ankle_y_vel" joint="right_ankle_y" kv="20.0" ctrlrange="-20 20"/>
    <motor name="right_ankle_y_tau" joint="right_ankle_y" ctrlrange="-150.0 150.0"/>
    <position name="right_ankle_x_pos" joint="right_ankle_x" kp="400.0" ctrlrange="-0.26179938779914941 0.6108652381980153"/>
    <velocity name="right_ankle_x_vel" joint="right_ankle_x" kv="20.0" ctrlrange="-20 20"/>
    <motor name="right_ankle_x_tau" joint="right_ankle_x" ctrlrange="-150.0 150.0"/>
  </actuator>
  <sensor>
    <touch name="left_touch" site="left_sole_pad"/>
    <touch name="right_touch" site="right_sole_pad"/>
    <framepos name="left_sole_pos" objtype="site" objname="left_sole"/>
    <framepos name="right_sole_pos" objtype="site" objname="right_sole"/>
    <framequat name="torso_quat" objtype="site" objname="imu"/>
    <gyro name="torso_gyro" site="imu"/>
    <velocimeter name="torso_linvel" site="imu"/>
    <accelerometer name="torso_accel" site="imu"/>
    <subtreecom name="com_pos" body="torso"/>
    <subtreelinvel name="com_vel" body="torso"/>
  </sensor>
</mujoco>
