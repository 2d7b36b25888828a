# SMPL-H joints (52: the 22 body joints, then 15 per hand in MANO's order index, middle, pinky, ring, thumb,
# left hand first; SMPL-X's first 55 minus jaw and eyes) -> Anny joints, with the fit's weights. The index,
# middle and pinky bases fix the wrist's orientation; the other finger joints are not fitted (the hands are
# what grip generates). The same map fits Anny to SMPL-X bodies when retargeting (grip.retarget).
name: smplh52
order: [pelvis, left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle, right_ankle, spine3, left_foot, right_foot, neck, left_collar, right_collar, head, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_index1, left_index2, left_index3, left_middle1, left_middle2, left_middle3, left_pinky1, left_pinky2, left_pinky3, left_ring1, left_ring2, left_ring3, left_thumb1, left_thumb2, left_thumb3, right_index1, right_index2, right_index3, right_middle1, right_middle2, right_middle3, right_pinky1, right_pinky2, right_pinky3, right_ring1, right_ring2, right_ring3, right_thumb1, right_thumb2, right_thumb3]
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
  left_index1: [finger2-1.L, 1.0]
  left_middle1: [finger3-1.L, 1.0]
  left_pinky1: [finger5-1.L, 1.0]
  right_index1: [finger2-1.R, 1.0]
  right_middle1: [finger3-1.R, 1.0]
  right_pinky1: [finger5-1.R, 1.0]
trunk: [pelvis, left_hip, right_hip, spine1, neck, left_collar, right_collar]
# The models put the hips, spine, neck, collars and head at different points of the body (a few cm, the same in
# every frame): these targets are matched up to a constant offset in their joint's frame, fitted with the phenotype.
offsets: [pelvis, left_hip, right_hip, spine1, spine2, spine3, neck, left_collar, right_collar, head]
