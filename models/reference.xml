<mujoco model="rlv_landing_native">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.0002" impratio="8991" cone="elliptic" solver="CG">
    <flag autoreset="disable" island="disable"/>
  </option>

  <size nkey="2"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35"/>
  </visual>

  <asset>
    <texture type="skybox" colorspace="auto" name="sky" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.05 0.08 0.15" width="512" height="3072"/>
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" mark="edge" rgb1="0.42 0.45 0.38" rgb2="0.5 0.53 0.45" markrgb="0.6 0.63 0.55" width="512" height="512"/>
    <material name="ground" texture="grid" texuniform="true" reflectance="0.1"/>
  </asset>

  <worldbody>
    <geom name="ground" size="40 40 1" type="plane" contype="0" conaffinity="0" rgba="1 1 1 1" material="ground"/>
    <light pos="0 0 20"/>
    <body name="vehicle" pos="0 0 5.7507">
      <inertial pos="0 0 0" mass="6000" diaginertia="75000 75000 4500"/>
      <joint name="free" type="free"/>
      <geom name="hull" size="1.225 4.5" type="cylinder" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 0.6"/>
      <site name="cg" size="0.05"/>
      <site name="A0" size="0.04" pos="1.12 0 -2.75"/>
      <site name="B0" size="0.04" pos="0.9 0 -4.2"/>
      <site name="A1" size="0.04" pos="0 1.12 -2.75"/>
      <site name="B1" size="0.04" pos="0 0.9 -4.2"/>
      <site name="A2" size="0.04" pos="-1.12 0 -2.75"/>
      <site name="B2" size="0.04" pos="-0.9 0 -4.2"/>
      <site name="A3" size="0.04" pos="0 -1.12 -2.75"/>
      <site name="B3" size="0.04" pos="0 -0.9 -4.2"/>
      <camera name="track" quat="0.780227 0.494771 0.204941 0.323181" pos="14.2307 -14.2307 7.11536" mode="trackcom"/>
      <body name="shell0" pos="0.9 0 -4.2">
        <inertial pos="3.15 0 -1.4" mass="0.05" diaginertia="5e-05 5e-05 5e-05"/>
        <joint name="hinge0" axis="0 1 0"/>
        <geom name="shellgeom0" size="0.06 1.72355" pos="1.575 0 -0.7" quat="0.838492 0 -0.544914 0" type="capsule" contype="0" conaffinity="0" rgba="0.3 0.35 0.45 1"/>
        <site name="C0" size="0.04" pos="3.15 0 -1.4"/>
        <body name="foot0" pos="3.15 0 -1.4">
          <inertial pos="0 0 0" mass="49.95" diaginertia="0.04995 0.04995 0.04995"/>
          <joint name="ankle0" type="ball"/>
          <geom name="pad0" size="0.15" contype="0" conaffinity="0" rgba="0.8 0.5 0.2 1"/>
        </body>
      </body>
      <body name="shell1" pos="0 0.9 -4.2">
        <inertial pos="0 3.15 -1.4" mass="0.05" diaginertia="5e-05 5e-05 5e-05"/>
        <joint name="hinge1" axis="-1 0 0"/>
        <geom name="shellgeom1" size="0.06 1.72355" pos="0 1.575 -0.7" quat="0.838492 0.544914 0 0" type="capsule" contype="0" conaffinity="0" rgba="0.3 0.35 0.45 1"/>
        <site name="C1" size="0.04" pos="0 3.15 -1.4"/>
        <body name="foot1" pos="0 3.15 -1.4">
          <inertial pos="0 0 0" mass="49.95" diaginertia="0.04995 0.04995 0.04995"/>
          <joint name="ankle1" type="ball"/>
          <geom name="pad1" size="0.15" contype="0" conaffinity="0" rgba="0.8 0.5 0.2 1"/>
        </body>
      </body>
      <body name="shell2" pos="-0.9 0 -4.2">
        <inertial pos="-3.15 0 -1.4" mass="0.05" diaginertia="5e-05 5e-05 5e-05"/>
        <joint name="hinge2" axis="0 -1 0"/>
        <geom name="shellgeom2" size="0.06 1.72355" pos="-1.575 0 -0.7" quat="0.838492 0 0.544914 0" type="capsule" contype="0" conaffinity="0" rgba="0.3 0.35 0.45 1"/>
        <site name="C2" size="0.04" pos="-3.15 0 -1.4"/>
        <body name="foot2" pos="-3.15 0 -1.4">
          <inertial pos="0 0 0" mass="49.95" diaginertia="0.04995 0.04995 0.04995"/>
          <joint name="ankle2" type="ball"/>
          <geom name="pad2" size="0.15" contype="0" conaffinity="0" rgba="0.8 0.5 0.2 1"/>
        </body>
      </body>
      <body name="shell3" pos="0 -0.9 -4.2">
        <inertial pos="0 -3.15 -1.4" mass="0.05" diaginertia="5e-05 5e-05 5e-05"/>
        <joint name="hinge3" axis="1 0 0"/>
        <geom name="shellgeom3" size="0.06 1.72355" pos="0 -1.575 -0.7" quat="0.838492 -0.544914 0 0" type="capsule" contype="0" conaffinity="0" rgba="0.3 0.35 0.45 1"/>
        <site name="C3" size="0.04" pos="0 -3.15 -1.4"/>
        <body name="foot3" pos="0 -3.15 -1.4">
          <inertial pos="0 0 0" mass="49.95" diaginertia="0.04995 0.04995 0.04995"/>
          <joint name="ankle3" type="ball"/>
          <geom name="pad3" size="0.15" contype="0" conaffinity="0" rgba="0.8 0.5 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair geom1="ground" geom2="pad0" name="spring0" condim="6" friction="0.5 0.5 2.25 2.25 2.25" solref="-38467.6 0" solreffriction="0 -0.787976" solimp="0.000448617 0.001 0.441303 0.000101872 16.9708"/>
    <pair geom1="ground" geom2="pad0" name="damper0" friction="0.5 0.5 0 0 0" solref="0 -76.4215" solreffriction="0 -0.787976" solimp="0.0001 0.001"/>
    <pair geom1="ground" geom2="pad1" name="spring1" condim="6" friction="0.5 0.5 2.25 2.25 2.25" solref="-38467.6 0" solreffriction="0 -0.787976" solimp="0.000448617 0.001 0.441303 0.000101872 16.9708"/>
    <pair geom1="ground" geom2="pad1" name="damper1" friction="0.5 0.5 0 0 0" solref="0 -76.4215" solreffriction="0 -0.787976" solimp="0.0001 0.001"/>
    <pair geom1="ground" geom2="pad2" name="spring2" condim="6" friction="0.5 0.5 2.25 2.25 2.25" solref="-38467.6 0" solreffriction="0 -0.787976" solimp="0.000448617 0.001 0.441303 0.000101872 16.9708"/>
    <pair geom1="ground" geom2="pad2" name="damper2" friction="0.5 0.5 0 0 0" solref="0 -76.4215" solreffriction="0 -0.787976" solimp="0.0001 0.001"/>
    <pair geom1="ground" geom2="pad3" name="spring3" condim="6" friction="0.5 0.5 2.25 2.25 2.25" solref="-38467.6 0" solreffriction="0 -0.787976" solimp="0.000448617 0.001 0.441303 0.000101872 16.9708"/>
    <pair geom1="ground" geom2="pad3" name="damper3" friction="0.5 0.5 0 0 0" solref="0 -76.4215" solreffriction="0 -0.787976" solimp="0.0001 0.001"/>
  </contact>

  <tendon>
    <spatial name="pillar0" limited="true" range="3.83747 4.08747" solreflimit="-246493 0" solimplimit="0.001 0.001" solreffriction="0 -22.4193" solimpfriction="0.001 0.001" frictionloss="90.9528" width="0.05" stiffness="170694 999536 1.33543e+07" damping="0 81058.9" rgba="0.9 0.2 0.2 1" springlength="4.08747">
      <site site="A0"/>
      <site site="C0"/>
    </spatial>
    <spatial name="pillar1" limited="true" range="3.83747 4.08747" solreflimit="-246493 0" solimplimit="0.001 0.001" solreffriction="0 -22.4193" solimpfriction="0.001 0.001" frictionloss="90.9528" width="0.05" stiffness="170694 999536 1.33543e+07" damping="0 81058.9" rgba="0.9 0.2 0.2 1" springlength="4.08747">
      <site site="A1"/>
      <site site="C1"/>
    </spatial>
    <spatial name="pillar2" limited="true" range="3.83747 4.08747" solreflimit="-246493 0" solimplimit="0.001 0.001" solreffriction="0 -22.4193" solimpfriction="0.001 0.001" frictionloss="90.9528" width="0.05" stiffness="170694 999536 1.33543e+07" damping="0 81058.9" rgba="0.9 0.2 0.2 1" springlength="4.08747">
      <site site="A2"/>
      <site site="C2"/>
    </spatial>
    <spatial name="pillar3" limited="true" range="3.83747 4.08747" solreflimit="-246493 0" solimplimit="0.001 0.001" solreffriction="0 -22.4193" solimpfriction="0.001 0.001" frictionloss="90.9528" width="0.05" stiffness="170694 999536 1.33543e+07" damping="0 81058.9" rgba="0.9 0.2 0.2 1" springlength="4.08747">
      <site site="A3"/>
      <site site="C3"/>
    </spatial>
    <spatial name="gas0" width="0.01" stiffness="959319 4.37039e+07 1.21153e+09" rgba="0.9 0.2 0.2 0" springlength="3.92247 5.08747">
      <site site="A0"/>
      <site site="C0"/>
    </spatial>
    <spatial name="gas1" width="0.01" stiffness="959319 4.37039e+07 1.21153e+09" rgba="0.9 0.2 0.2 0" springlength="3.92247 5.08747">
      <site site="A1"/>
      <site site="C1"/>
    </spatial>
    <spatial name="gas2" width="0.01" stiffness="959319 4.37039e+07 1.21153e+09" rgba="0.9 0.2 0.2 0" springlength="3.92247 5.08747">
      <site site="A2"/>
      <site site="C2"/>
    </spatial>
    <spatial name="gas3" width="0.01" stiffness="959319 4.37039e+07 1.21153e+09" rgba="0.9 0.2 0.2 0" springlength="3.92247 5.08747">
      <site site="A3"/>
      <site site="C3"/>
    </spatial>
  </tendon>

  <actuator>
    <general name="preload0" tendon="pillar0" ctrllimited="false" biastype="affine" gainprm="0" biasprm="26693.2"/>
    <general name="preload1" tendon="pillar1" ctrllimited="false" biastype="affine" gainprm="0" biasprm="26693.2"/>
    <general name="preload2" tendon="pillar2" ctrllimited="false" biastype="affine" gainprm="0" biasprm="26693.2"/>
    <general name="preload3" tendon="pillar3" ctrllimited="false" biastype="affine" gainprm="0" biasprm="26693.2"/>
  </actuator>

  <sensor>

    <tendonpos tendon="pillar0" name="length0"/>

    <tendonvel tendon="pillar0" name="rate0"/>

    <tendonlimitfrc tendon="pillar0" name="limit0"/>
    <distance geom1="pad0" geom2="ground" name="distance0" cutoff="0.5"/>
    <contact geom1="pad0" geom2="ground" num="2" data="found force dist normal tangent linvel" reduce="mindist" name="contact0"/>
    <framepos objtype="site" objname="A0" name="A0pos"/>
    <framepos objtype="site" objname="B0" name="B0pos"/>
    <framepos objtype="site" objname="C0" name="C0pos"/>

    <tendonpos tendon="pillar1" name="length1"/>

    <tendonvel tendon="pillar1" name="rate1"/>

    <tendonlimitfrc tendon="pillar1" name="limit1"/>
    <distance geom1="pad1" geom2="ground" name="distance1" cutoff="0.5"/>
    <contact geom1="pad1" geom2="ground" num="2" data="found force dist normal tangent linvel" reduce="mindist" name="contact1"/>
    <framepos objtype="site" objname="A1" name="A1pos"/>
    <framepos objtype="site" objname="B1" name="B1pos"/>
    <framepos objtype="site" objname="C1" name="C1pos"/>

    <tendonpos tendon="pillar2" name="length2"/>

    <tendonvel tendon="pillar2" name="rate2"/>

    <tendonlimitfrc tendon="pillar2" name="limit2"/>
    <distance geom1="pad2" geom2="ground" name="distance2" cutoff="0.5"/>
    <contact geom1="pad2" geom2="ground" num="2" data="found force dist normal tangent linvel" reduce="mindist" name="contact2"/>
    <framepos objtype="site" objname="A2" name="A2pos"/>
    <framepos objtype="site" objname="B2" name="B2pos"/>
    <framepos objtype="site" objname="C2" name="C2pos"/>

    <tendonpos tendon="pillar3" name="length3"/>

    <tendonvel tendon="pillar3" name="rate3"/>

    <tendonlimitfrc tendon="pillar3" name="limit3"/>
    <distance geom1="pad3" geom2="ground" name="distance3" cutoff="0.5"/>
    <contact geom1="pad3" geom2="ground" num="2" data="found force dist normal tangent linvel" reduce="mindist" name="contact3"/>
    <framepos objtype="site" objname="A3" name="A3pos"/>
    <framepos objtype="site" objname="B3" name="B3pos"/>
    <framepos objtype="site" objname="C3" name="C3pos"/>
    <accelerometer site="cg" name="cg_accel"/>
    <velocimeter site="cg" name="cg_velocity"/>
    <distance geom1="pad0" geom2="ground" name="clearance_pad0" cutoff="0.5"/>
    <distance geom1="pad1" geom2="ground" name="clearance_pad1" cutoff="0.5"/>
    <distance geom1="pad2" geom2="ground" name="clearance_pad2" cutoff="0.5"/>
    <distance geom1="pad3" geom2="ground" name="clearance_pad3" cutoff="0.5"/>
  </sensor>

  <keyframe>
    <key name="cond1" qpos="0 0 5.7507 1 0 0 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0" qvel="0 0 -3.5 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
    <key name="droptest" qpos="0 0 5.8512 1 0.000185199 -0.000308666 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0 0.00022342 1 0 0 0"/>
  </keyframe>
</mujoco>
