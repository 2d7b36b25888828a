# Mixamo / Unity-humanoid joint names (as in many BVH and FBX exports; a "mixamorig:" prefix is dropped)
# -> Anny joints, with the fit's weights as in smplh52: the arms and hand bases most, the trunk, head and legs
# a quarter to a half. Mixamo's LeftArm is the shoulder joint, LeftForeArm the elbow, LeftHand the wrist.
name: mixamo
strip_prefix: "mixamorig:"
targets:
  Hips: [root, 1.0]
  LeftUpLeg: [upperleg01.L, 0.5]
  RightUpLeg: [upperleg01.R, 0.5]
  Spine: [spine05, 0.25]
  LeftLeg: [lowerleg01.L, 0.5]
  RightLeg: [lowerleg01.R, 0.5]
  Spine1: [spine03, 0.25]
  LeftFoot: [foot.L, 0.5]
  RightFoot: [foot.R, 0.5]
  Spine2: [spine01, 0.25]
  LeftToeBase: [toe1-1.L, 0.25]
  RightToeBase: [toe1-1.R, 0.25]
  Neck: [neck01, 0.25]
  LeftShoulder: [clavicle.L, 0.25]
  RightShoulder: [clavicle.R, 0.25]
  Head: [head, 0.25]
  LeftArm: [upperarm01.L, 1.0]
  RightArm: [upperarm01.R, 1.0]
  LeftForeArm: [lowerarm01.L, 1.0]
  RightForeArm: [lowerarm01.R, 1.0]
  LeftHand: [wrist.L, 2.0]
  RightHand: [wrist.R, 2.0]
  LeftHandIndex1: [finger2-1.L, 1.0]
  LeftHandMiddle1: [finger3-1.L, 1.0]
  LeftHandPinky1: [finger5-1.L, 1.0]
  RightHandIndex1: [finger2-1.R, 1.0]
  RightHandMiddle1: [finger3-1.R, 1.0]
  RightHandPinky1: [finger5-1.R, 1.0]
trunk: [Hips, LeftUpLeg, RightUpLeg, Spine, Neck, LeftShoulder, RightShoulder]
# As in smplh52: the hips, spine, neck, shoulders (collars) and head are matched up to a constant offset in their
# joint's frame, fitted with the phenotype.
offsets: [Hips, LeftUpLeg, RightUpLeg, Spine, Spine1, Spine2, Neck, LeftShoulder, RightShoulder, Head]
