# A2D2 raw ids -> sphnet's five classes: ORIGINAL map of the SphNet code (S2AE SphSampling_a2d2
# map_name_to_label + semantic_classes.py map_a2d2_to_nuscenes_label), kept for parity, bugs included:
# 50 RD normal street -> man-made, 52 Buildings -> ignore (S2AE listed 52 under ignore and man-made and
# tested ignore first), unknown colours -> vehicle (S2AE gave them index 0, "Car 1"; sphnet's adapter
# gives unknown colours id 255, mapped to vehicle here to reproduce that), lane lines and parking -> ignore.
name: a2d2-s2ae
description: A2D2 semantic classes (index 0..54 as in S2AE, 255 = unknown colour) to the five SphNet classes
default: ignore      # S2AE sent unlisted ids to 0
classes:
  ignore: [25, 26, 28, 29, 34, 36, 37, 38, 39, 41, 42, 44, 46, 47, 49, 51, 52, 53, 54]
  vehicle: [0, 1, 2, 3, 4, 5, 6, 7, 11, 12, 13, 14, 15, 16, 23, 24, 31, 255]
  person: [8, 9, 10]
  ground: [27, 32, 33, 40, 45]
  man-made: [17, 18, 19, 20, 21, 22, 30, 35, 48, 50]
  vegetation: [43]
names:
  0: Car 1
  1: Car 2
  2: Car 3
  3: Car 4
  4: Bicycle 1
  5: Bicycle 2
  6: Bicycle 3
  7: Bicycle 4
  8: Pedestrian 1
  9: Pedestrian 2
  10: Pedestrian 3
  11: Truck 1
  12: Truck 2
  13: Truck 3
  14: Small vehicles 1
  15: Small vehicles 2
  16: Small vehicles 3
  17: Traffic signal 1
  18: Traffic signal 2
  19: Traffic signal 3
  20: Traffic sign 1
  21: Traffic sign 2
  22: Traffic sign 3
  23: Utility vehicle 1
  24: Utility vehicle 2
  25: Sidebars
  26: Speed bumper
  27: Curbstone
  28: Solid line
  29: Irrelevant signs
  30: Road blocks
  31: Tractor
  32: Non-drivable street
  33: Zebra crossing
  34: Obstacles / trash
  35: Poles
  36: RD restricted area
  37: Animals
  38: Grid structure
  39: Signal corpus
  40: Drivable cobblestone
  41: Electronic traffic
  42: Slow drive area
  43: Nature object
  44: Parking area
  45: Sidewalk
  46: Ego car
  47: Painted driv. instr.
  48: Traffic guide obj.
  49: Dashed line
  50: RD normal street
  51: Sky
  52: Buildings
  53: Blurred area
  54: Rain dirt
  255: unknown colour
