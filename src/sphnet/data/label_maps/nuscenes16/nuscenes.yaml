# nuScenes-lidarseg raw ids (the uint8 category index stored in the *_lidarseg.bin files, category.json
# 'index', standard 32-class table) -> the 16 classes of the nuScenes-lidarseg challenge, as the
# nuscenes-devkit maps them (nuscenes/eval/lidarseg/utils.py, LidarsegClassMapper.get_fine2coarse).
name: nuscenes
taxonomy: nuscenes16
description: nuScenes-lidarseg 32-class category index to the 16 challenge classes
default: null        # an id not listed below is an error (LabelMapError)
classes:
  ignore: [0, 1, 5, 7, 8, 10, 11, 13, 19, 20, 29, 31]
  # noise, animal, personal_mobility, stroller, wheelchair, debris, pushable_pullable, bicycle_rack,
  # ambulance, police, static.other, ego
  barrier: [9]
  bicycle: [14]
  bus: [15, 16]
  car: [17]
  construction_vehicle: [18]
  motorcycle: [21]
  pedestrian: [2, 3, 4, 6]          # adult, child, construction_worker, police_officer
  traffic_cone: [12]
  trailer: [22]
  truck: [23]
  driveable_surface: [24]
  other_flat: [25]
  sidewalk: [26]
  terrain: [27]
  manmade: [28]
  vegetation: [30]
names:
  0: noise
  1: animal
  2: human.pedestrian.adult
  3: human.pedestrian.child
  4: human.pedestrian.construction_worker
  5: human.pedestrian.personal_mobility
  6: human.pedestrian.police_officer
  7: human.pedestrian.stroller
  8: human.pedestrian.wheelchair
  9: movable_object.barrier
  10: movable_object.debris
  11: movable_object.pushable_pullable
  12: movable_object.trafficcone
  13: static_object.bicycle_rack
  14: vehicle.bicycle
  15: vehicle.bus.bendy
  16: vehicle.bus.rigid
  17: vehicle.car
  18: vehicle.construction
  19: vehicle.emergency.ambulance
  20: vehicle.emergency.police
  21: vehicle.motorcycle
  22: vehicle.trailer
  23: vehicle.truck
  24: flat.driveable_surface
  25: flat.other
  26: flat.sidewalk
  27: flat.terrain
  28: static.manmade
  29: static.other
  30: static.vegetation
  31: vehicle.ego
