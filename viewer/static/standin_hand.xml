<!-- A stand-in 5-finger right hand for the annotation UI until fcg.robot's hand is merged.
     Follows docs/architecture.md: site `hand` at the palm surface centre, x towards the fingers,
     z the palm normal (fingers close towards +z), thumb on -y; 5 actuated joints in the order
     thumb opposition, thumb flexion, index, middle, ring (little coupled to ring); distal joints
     coupled to their proximal joint. Sites tip_<finger> and mid_<finger>. -->
<mujoco model="standin_hand">
  <compiler angle="radian"/>
  <default>
    <joint type="hinge" axis="0 -1 0" range="0 1.6" damping="0.1"/>
    <geom type="capsule" size="0.009" rgba="0.85 0.75 0.65 1" mass="0.02"/>
    <site size="0.004" rgba="1 0 0 1" group="4"/>
  </default>
  <worldbody>
    <body name="palm">
      <geom name="palm" type="box" size="0.045 0.04 0.014" pos="0 0 -0.014" rgba="0.3 0.3 0.35 1" mass="0.3"/>
      <site name="hand" pos="0 0 0"/>
      <body name="index_prox" pos="0.045 -0.027 0">
        <joint name="index_prox"/>
        <geom fromto="0 0 0 0.045 0 0"/>
        <site name="mid_index" pos="0.045 0 0"/>
        <body name="index_dist" pos="0.045 0 0">
          <joint name="index_dist"/>
          <geom fromto="0 0 0 0.03 0 0"/>
          <site name="tip_index" pos="0.039 0 0"/>
        </body>
      </body>
      <body name="middle_prox" pos="0.045 -0.009 0">
        <joint name="middle_prox"/>
        <geom fromto="0 0 0 0.05 0 0"/>
        <site name="mid_middle" pos="0.05 0 0"/>
        <body name="middle_dist" pos="0.05 0 0">
          <joint name="middle_dist"/>
          <geom fromto="0 0 0 0.032 0 0"/>
          <site name="tip_middle" pos="0.041 0 0"/>
        </body>
      </body>
      <body name="ring_prox" pos="0.045 0.009 0">
        <joint name="ring_prox"/>
        <geom fromto="0 0 0 0.045 0 0"/>
        <site name="mid_ring" pos="0.045 0 0"/>
        <body name="ring_dist" pos="0.045 0 0">
          <joint name="ring_dist"/>
          <geom fromto="0 0 0 0.03 0 0"/>
          <site name="tip_ring" pos="0.039 0 0"/>
        </body>
      </body>
      <body name="little_prox" pos="0.04 0.027 0">
        <joint name="little_prox"/>
        <geom fromto="0 0 0 0.035 0 0"/>
        <site name="mid_little" pos="0.035 0 0"/>
        <body name="little_dist" pos="0.035 0 0">
          <joint name="little_dist"/>
          <geom fromto="0 0 0 0.025 0 0"/>
          <site name="tip_little" pos="0.034 0 0"/>
        </body>
      </body>
      <body name="thumb_base" pos="-0.01 -0.045 0" euler="0 0 -1.0472">
        <joint name="thumb_opp" axis="1 0 0" range="0 1.6"/>
        <geom fromto="0 0 0 0.03 0 0"/>
        <body name="thumb_prox" pos="0.03 0 0">
          <joint name="thumb_flex"/>
          <geom fromto="0 0 0 0.035 0 0"/>
          <site name="mid_thumb" pos="0.035 0 0"/>
          <body name="thumb_dist" pos="0.035 0 0">
            <joint name="thumb_dist"/>
            <geom fromto="0 0 0 0.025 0 0"/>
            <site name="tip_thumb" pos="0.034 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="index_dist" joint2="index_prox" polycoef="0 1 0 0 0"/>
    <joint joint1="middle_dist" joint2="middle_prox" polycoef="0 1 0 0 0"/>
    <joint joint1="ring_dist" joint2="ring_prox" polycoef="0 1 0 0 0"/>
    <joint joint1="little_prox" joint2="ring_prox" polycoef="0 1 0 0 0"/>
    <joint joint1="little_dist" joint2="ring_prox" polycoef="0 1 0 0 0"/>
    <joint joint1="thumb_dist" joint2="thumb_flex" polycoef="0 1 0 0 0"/>
  </equality>
  <actuator>
    <position name="thumb_opp" joint="thumb_opp" kp="2" ctrlrange="0 1.6"/>
    <position name="thumb_flex" joint="thumb_flex" kp="2" ctrlrange="0 1.6"/>
    <position name="index" joint="index_prox" kp="2" ctrlrange="0 1.6"/>
    <position name="middle" joint="middle_prox" kp="2" ctrlrange="0 1.6"/>
    <position name="ring" joint="ring_prox" kp="2" ctrlrange="0 1.6"/>
  </actuator>
</mujoco>
