# Waymo Open Dataset 3-D segmentation raw ids (Segmentation.Type enum, channel 1 of the lidar
# segmentation range image) -> sphnet's five classes.
# ORIGINAL map of the SphNet code (S2AE map_waymo_to_nuscenes_label), kept for parity.
name: waymo-s2ae
description: Waymo Open segmentation types to the five SphNet classes
default: ignore      # S2AE sent unlisted ids to 0
classes:
  ignore: [0]
  vehicle: [1, 2, 3, 4, 5, 6, 12, 13]   # riders (5 motorcyclist, 6 bicyclist) are vehicle
  person: [7]
  ground: [17, 18, 19, 20, 21, 22]
  man-made: [8, 9, 10, 11, 14]
  vegetation: [15, 16]
names:
  0: undefined
  1: car
  2: truck
  3: bus
  4: other_vehicle
  5: motorcyclist
  6: bicyclist
  7: pedestrian
  8: sign
  9: traffic_light
  10: pole
  11: construction_cone
  12: bicycle
  13: motorcycle
  14: building
  15: vegetation
  16: tree_trunk
  17: curb
  18: road
  19: lane_marker
  20: other_ground
  21: walkable
  22: sidewalk
