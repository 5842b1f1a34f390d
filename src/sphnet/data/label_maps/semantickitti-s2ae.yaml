# SemanticKITTI raw semantic ids (lower 16 bits of the .label word) -> sphnet's five classes.
# ORIGINAL map of the SphNet code (S2AE src/semantic_classes.py, map_kitti_to_nuscenes_label), kept
# for parity with its results, bug included (44 parking -> ignore). Prefer semantickitti.yaml.
name: semantickitti-s2ae
description: SemanticKITTI raw ids (semantic-kitti-api ontology) to the five SphNet classes
default: ignore      # S2AE sent unlisted ids to 0 (with a printed warning)
classes:
  ignore: [0, 1, 44, 99]             # unlabeled, outlier, parking (S2AE bug), other-object
  vehicle: [10, 11, 13, 15, 16, 18, 20, 31, 32, 252, 253, 255, 256, 257, 258, 259]
  # riders (31 bicyclist, 32 motorcyclist, 253, 255) stay vehicle as in S2AE: the rider and the
  # two-wheeler are one object at LiDAR resolution
  person: [30, 254]
  ground: [40, 48, 49, 60, 72]
  man-made: [50, 51, 52, 80, 81]
  vegetation: [70, 71]
names:
  0: unlabeled
  1: outlier
  10: car
  11: bicycle
  13: bus
  15: motorcycle
  16: on-rails
  18: truck
  20: other-vehicle
  30: person
  31: bicyclist
  32: motorcyclist
  40: road
  44: parking
  48: sidewalk
  49: other-ground
  50: building
  51: fence
  52: other-structure
  60: lane-marking
  70: vegetation
  71: trunk
  72: terrain
  80: pole
  81: traffic-sign
  99: other-object
  252: moving-car
  253: moving-bicyclist
  254: moving-person
  255: moving-motorcyclist
  256: moving-on-rails
  257: moving-bus
  258: moving-truck
  259: moving-other-vehicle
