# SemanticKITTI raw semantic ids (lower 16 bits of the .label word) -> the 19 SemanticKITTI benchmark classes:
# semantic-kitti-api's learning_map (config/semantic-kitti.yaml), moving classes merged into their static ones.
# Also used for the built-in simulator, which writes SemanticKITTI ids.
name: semantickitti
taxonomy: semantickitti19
description: SemanticKITTI raw ids (semantic-kitti-api ontology) to the 19 SemanticKITTI benchmark classes
default: null        # an id not listed below is an error (LabelMapError), never a silent class
classes:
  unlabeled: [0, 1, 52, 99]         # unlabeled, outlier, other-structure, other-object
  car: [10, 252]
  bicycle: [11]
  motorcycle: [15]
  truck: [18, 258]
  other-vehicle: [13, 16, 20, 256, 257, 259]   # bus, on-rails, other-vehicle and their moving ones
  person: [30, 254]
  bicyclist: [31, 253]
  motorcyclist: [32, 255]
  road: [40, 60]                    # lane-marking is road
  parking: [44]
  sidewalk: [48]
  other-ground: [49]
  building: [50]
  fence: [51]
  vegetation: [70]
  trunk: [71]
  terrain: [72]
  pole: [80]
  traffic-sign: [81]
# the raw id each class is written back as (learning_map_inv); a class not listed: its smallest raw id
inverse: {other-vehicle: 20}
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
