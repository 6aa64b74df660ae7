<mujoco model="exo_biped_1.800m">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>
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
            <geom name="left_exo_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="2" conaffinity="4" />
          </body>
          <body name="left_shank" pos="0 0 -0.441">
            <joint name="left_knee" type="hinge" axis="0 1 0" range="0 2.3561944901923448" actuatorfrcrange="-200.0 200.0"/>
            <geom name="left_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 -0.20699999999999999" mass="4.4874999999999998" rgba="0.87 0.72 0.62 1" contype="2" conaffinity="5" />
            <body name="left_exo_shank" pos="0.050000000000000003 0 -0.20699999999999999">
              <geom name="left_exo_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="2" conaffinity="4" />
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
            <geom name="right_exo_thigh" type="box" size="0.050000000000000003 0.050000000000000003 0.2205" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="4" conaffinity="2" />
          </body>
          <body name="right_shank" pos="0 0 -0.441">
            <joint name="right_knee" type="hinge" axis="-0 1 -0" range="0 2.3561944901923448" actuatorfrcrange="-200.0 200.0"/>
            <geom name="right_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 -0.20699999999999999" mass="4.4874999999999998" rgba="0.87 0.72 0.62 1" contype="4" conaffinity="3" />
            <body name="right_exo_shank" pos="0.050000000000000003 0 -0.20699999999999999">
              <geom name="right_exo_shank" type="box" size="0.050000000000000003 0.050000000000000003 0.20699999999999999" pos="0 0 0" mass="2" rgba="0.35 0.38 0.42 1" contype="4" conaffinity="2" />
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
    <general name="left_hip_z_stiffness" joint="left_hip_z" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_hip_z_damping" joint="left_hip_z" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_hip_z_drive" joint="left_hip_z" ctrllimited="false"/>
    <general name="left_hip_y_stiffness" joint="left_hip_y" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_hip_y_damping" joint="left_hip_y" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_hip_y_drive" joint="left_hip_y" ctrllimited="false"/>
    <general name="left_hip_x_stiffness" joint="left_hip_x" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_hip_x_damping" joint="left_hip_x" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_hip_x_drive" joint="left_hip_x" ctrllimited="false"/>
    <general name="left_knee_stiffness" joint="left_knee" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_knee_damping" joint="left_knee" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_knee_drive" joint="left_knee" ctrllimited="false"/>
    <general name="left_ankle_y_stiffness" joint="left_ankle_y" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_ankle_y_damping" joint="left_ankle_y" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_ankle_y_drive" joint="left_ankle_y" ctrllimited="false"/>
    <general name="left_ankle_x_stiffness" joint="left_ankle_x" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="left_ankle_x_damping" joint="left_ankle_x" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="left_ankle_x_drive" joint="left_ankle_x" ctrllimited="false"/>
    <general name="right_hip_z_stiffness" joint="right_hip_z" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_hip_z_damping" joint="right_hip_z" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_hip_z_drive" joint="right_hip_z" ctrllimited="false"/>
    <general name="right_hip_y_stiffness" joint="right_hip_y" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_hip_y_damping" joint="right_hip_y" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_hip_y_drive" joint="right_hip_y" ctrllimited="false"/>
    <general name="right_hip_x_stiffness" joint="right_hip_x" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_hip_x_damping" joint="right_hip_x" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_hip_x_drive" joint="right_hip_x" ctrllimited="false"/>
    <general name="right_knee_stiffness" joint="right_knee" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_knee_damping" joint="right_knee" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_knee_drive" joint="right_knee" ctrllimited="false"/>
    <general name="right_ankle_y_stiffness" joint="right_ankle_y" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_ankle_y_damping" joint="right_ankle_y" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_ankle_y_drive" joint="right_ankle_y" ctrllimited="false"/>
    <general name="right_ankle_x_stiffness" joint="right_ankle_x" gaintype="affine" gainprm="0 1 0" ctrlrange="-5000.0 0"/>
    <general name="right_ankle_x_damping" joint="right_ankle_x" gaintype="affine" gainprm="0 0 1" ctrlrange="-500.0 0"/>
    <motor name="right_ankle_x_drive" joint="right_ankle_x" ctrllimited="false"/>
  </actuator>
  <sensor>
    <touch name="left_touch" site="left_sole_pad"/>
    <touch name="right_touch" site="right_sole_pad"/>
    <framepos name="left_sole_pos" objtype="site" objname="left_sole"/>
    <framepos name="right_sole_pos" objtype="site" objname="right_sole"/>
    <contact name="left_grf" geom1="floor" geom2="left_foot" data="force" reduce="netforce" num="1"/>
    <contact name="right_grf" geom1="floor" geom2="right_foot" data="force" reduce="netforce" num="1"/>
    <contact name="leg_touch" subtree1="left_hip_z_link" subtree2="right_hip_z_link" data="found" num="1"/>
    <framequat name="torso_quat" objtype="site" objname="imu"/>
    <gyro name="torso_gyro" site="imu"/>
    <velocimeter name="torso_linvel" site="imu"/>
    <accelerometer name="torso_accel" site="imu"/>
    <subtreecom name="com_pos" body="torso"/>
    <subtreelinvel name="com_vel" body="torso"/>
  </sensor>
</mujoco>
