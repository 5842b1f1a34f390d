# The 19 classes of the SemanticKITTI single-scan benchmark (Behley et al., ICCV 2019), with class 0
# unlabelled: the classes of semantic-kitti-api's learning map (config/semantic-kitti.yaml), in its order.
# Colours: the api's colour of each class's raw id in learning_map_inv (the api lists BGR; these are RGB).
name: semantickitti19
description: SemanticKITTI's 19 benchmark classes and unlabelled (semantic-kitti-api learning map)
classes:                            # in id order; the first is the ignore class (id 0)
  - {name: unlabeled, color: [0, 0, 0]}
  - {name: car, color: [100, 150, 245]}
  - {name: bicycle, color: [100, 230, 245]}
  - {name: motorcycle, color: [30, 60, 150]}
  - {name: truck, color: [80, 30, 180]}
  - {name: other-vehicle, color: [0, 0, 255]}
  - {name: person, color: [255, 30, 30]}
  - {name: bicyclist, color: [255, 40, 200]}
  - {name: motorcyclist, color: [150, 30, 90]}
  - {name: road, color: [255, 0, 255]}
  - {name: parking, color: [255, 150, 255]}
  - {name: sidewalk, color: [75, 0, 75]}
  - {name: other-ground, color: [175, 0, 75]}
  - {name: building, color: [255, 200, 0]}
  - {name: fence, color: [255, 120, 50]}
  - {name: vegetation, color: [0, 175, 0]}
  - {name: trunk, color: [135, 60, 0]}
  - {name: terrain, color: [150, 240, 80]}
  - {name: pole, color: [255, 240, 150]}
  - {name: traffic-sign, color: [255, 0, 0]}
aliases: {unlabelled: unlabeled, ignore: unlabeled}
