# SemanticUSL raw semantic ids -> sphnet's five classes. SemanticUSL uses the SemanticKITTI ontology
# and file format; S2AE mapped it exactly like SemanticKITTI, so does sphnet.
# Default map: the original map with its parking bug corrected; the original is semanticusl-s2ae.yaml.
name: semanticusl
description: SemanticUSL raw ids (SemanticKITTI ontology) to the five SphNet classes
default: null        # an id not listed below is an error (LabelMapError), never a silent class
classes:
  ignore: [0, 1, 99]                 # unlabeled, outlier, other-object
  vehicle: [10, 11, 13, 15, 16, 18, 20, 31, 32, 252, 253, 255, 256, 257, 258, 259]
  # riders (31 bicyclist, 32 motorcyclist, 253, 255) stay vehicle as in S2AE: the rider and the
  # two-wheeler are one object at LiDAR resolution
  person: [30, 254]
  ground: [40, 44, 48, 49, 60, 72]
  # CORRECTION: 44 parking -> ground (S2AE: ignore). Parking areas are drivable ground, like road.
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
