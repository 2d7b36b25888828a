# MoGaze's skeleton joints and hand markers (grip.data.adapters.mogaze) -> Anny joints, with the fit's weights
# (1 where the joints coincide anatomically, 0.5 where they only approximately do).
name: mogaze
targets:
  base: [root, 1.0]
  pelvis: [spine04, 0.5]
  neck: [neck01, 1.0]
  head: [head, 0.5]
  linnerShoulder: [clavicle.L, 0.5]
  lShoulder: [upperarm01.L, 1.0]
  lElbow: [lowerarm01.L, 1.0]
  lWrist: [wrist.L, 1.0]
  lIndexMCP: [finger2-1.L, 0.5]
  lPinkyMCP: [finger5-1.L, 0.5]
  lHip: [upperleg01.L, 1.0]
  lKnee: [lowerleg01.L, 1.0]
  lAnkle: [foot.L, 1.0]
  lToe: [toe3-1.L, 0.5]
  rinnerShoulder: [clavicle.R, 0.5]
  rShoulder: [upperarm01.R, 1.0]
  rElbow: [lowerarm01.R, 1.0]
  rWrist: [wrist.R, 1.0]
  rIndexMCP: [finger2-1.R, 0.5]
  rPinkyMCP: [finger5-1.R, 0.5]
  rHip: [upperleg01.R, 1.0]
  rKnee: [lowerleg01.R, 1.0]
  rAnkle: [foot.R, 1.0]
  rToe: [toe3-1.R, 0.5]
trunk: [base, lHip, rHip, pelvis, neck, linnerShoulder, rinnerShoulder]
# The two skeletons put the base, pelvis, hips, neck, head and inner shoulders at different points (fitting
# their positions left those targets 50-70 mm off on captured data and pulled the wrists 6-11 mm): matched up to
# a constant offset in their joint's frame, fitted once per person with the phenotype.
offsets: [base, pelvis, neck, head, linnerShoulder, rinnerShoulder, lHip, rHip]
