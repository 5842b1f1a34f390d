# nuScenes-lidarseg raw ids (the uint8 category index stored in the *_lidarseg.bin files, category.json
# 'index', standard 32-class table) -> sphnet's five classes.
# Same as the original SphNet map (nuscenes-s2ae.yaml): no bug found in it.
name: nuscenes
description: nuScenes-lidarseg 32-class category index to the five SphNet classes
default: null        # an id not listed below is an error (LabelMapError)
classes:
  ignore: [0, 1, 5, 10, 11, 13, 29, 31]
  # noise, animal, personal_mobility, debris, pushable_pullable, bicycle_rack, static.other, ego
  vehicle: [14, 15, 16, 17, 18, 19, 20, 21, 22, 23]
  person: [2, 3, 4, 6, 7, 8]
  ground: [24, 25, 26, 27]
  man-made: [9, 12, 28]     # barrier, traffic cone, static.manmade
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
