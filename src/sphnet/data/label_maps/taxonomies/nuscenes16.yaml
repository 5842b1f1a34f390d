# The 16 classes of the nuScenes-lidarseg challenge (Fong et al., "Panoptic nuScenes", RA-L 2022), with
# class 0 ignore, in the order and with the colours of the challenge's coarse classes
# (nuscenes-devkit, nuscenes/eval/lidarseg/utils.py, LidarsegClassMapper).
name: nuscenes16
description: nuScenes-lidarseg's 16 challenge classes and ignore
classes:                            # in id order; the first is the ignore class (id 0)
  - {name: ignore, color: [0, 0, 0]}
  - {name: barrier, color: [112, 128, 144]}
  - {name: bicycle, color: [220, 20, 60]}
  - {name: bus, color: [255, 127, 80]}
  - {name: car, color: [255, 158, 0]}
  - {name: construction_vehicle, color: [233, 150, 70]}
  - {name: motorcycle, color: [255, 61, 99]}
  - {name: pedestrian, color: [0, 0, 230]}
  - {name: traffic_cone, color: [47, 79, 79]}
  - {name: trailer, color: [255, 140, 0]}
  - {name: truck, color: [255, 99, 71]}
  - {name: driveable_surface, color: [0, 207, 191]}
  - {name: other_flat, color: [175, 0, 75]}
  - {name: sidewalk, color: [75, 0, 75]}
  - {name: terrain, color: [112, 180, 60]}
  - {name: manmade, color: [222, 184, 135]}
  - {name: vegetation, color: [0, 175, 0]}
aliases: {noise: ignore}
