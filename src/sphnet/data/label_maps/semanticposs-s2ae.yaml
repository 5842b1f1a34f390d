# SemanticPOSS raw semantic ids (lower 16 bits of the .label word) -> sphnet's five classes.
# ORIGINAL map of the SphNet code (S2AE map_poss_to_nuscenes_label), kept for parity.
name: semanticposs-s2ae
description: SemanticPOSS raw ids to the five SphNet classes
default: ignore      # S2AE sent unlisted ids to 0
classes:
  ignore: [0]
  vehicle: [6, 7, 21]       # rider, car, bike (riders are vehicle, as for SemanticKITTI)
  person: [4, 5]
  ground: [22]
  man-made: [10, 11, 12, 13, 14, 15, 16, 17]
  vegetation: [8, 9]
names:
  0: unlabeled
  4: 1 person
  5: 2+ person
  6: rider
  7: car
  8: trunk
  9: plants
  10: traffic sign 1
  11: traffic sign 2
  12: traffic sign 3
  13: pole
  14: trashcan
  15: building
  16: cone/stone
  17: fence
  21: bike
  22: ground
