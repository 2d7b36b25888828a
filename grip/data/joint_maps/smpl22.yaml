# SMPL / SMPL-H / SMPL-X body joints (the first 22, SMPL's order) -> Anny joints, with the fit's weights.
# Each target: [Anny joint, weight]. The arms weigh most (the hands are placed from the wrists); the trunk, head
# and legs a quarter to a half: the models put a hip, the neck or the head at different points of the body.
# Without the hand bases the wrist's roll is free: prefer smplh52 where the data has finger joints.
name: smpl22
order: [pelvis, left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle, right_ankle, spine3,
        left_foot, right_foot, neck, left_collar, right_collar, head, left_shoulder, right_shoulder, left_elbow,
        right_elbow, left_wrist, right_wrist]
targets:
  pelvis: [root, 1.0]
  left_hip: [upperleg01.L, 0.5]
  right_hip: [upperleg01.R, 0.5]
  spine1: [spine05, 0.25]
  left_knee: [lowerleg01.L, 0.5]
  right_knee: [lowerleg01.R, 0.5]
  spine2: [spine03, 0.25]
  left_ankle: [foot.L, 0.5]
  right_ankle: [foot.R, 0.5]
  spine3: [spine01, 0.25]
  left_foot: [toe1-1.L, 0.25]
  right_foot: [toe1-1.R, 0.25]
  neck: [neck01, 0.25]
  left_collar: [clavicle.L, 0.25]
  right_collar: [clavicle.R, 0.25]
  head: [head, 0.25]
  left_shoulder: [upperarm01.L, 1.0]
  right_shoulder: [upperarm01.R, 1.0]
  left_elbow: [lowerarm01.L, 1.0]
  right_elbow: [lowerarm01.R, 1.0]
  left_wrist: [wrist.L, 2.0]
  right_wrist: [wrist.R, 2.0]
trunk: [pelvis, left_hip, right_hip, spine1, neck, left_collar, right_collar]
# The models put the hips, spine, neck, collars and head at different points of the body (a few cm, the same in
# every frame): these targets are matched up to a constant offset in their joint's frame, fitted with the phenotype.
offsets: [pelvis, left_hip, right_hip, spine1, spine2, spine3, neck, left_collar, right_collar, head]
