# PC-Urban raw class ids (column 0 of the *Label.txt files) -> sphnet's five classes.
# The class names of PC-Urban were not found; the ids below are those of the original SphNet map.
# Same as the original map (pcurban-s2ae.yaml): no bug could be checked without the names.
name: pcurban
description: PC-Urban raw ids (names unknown) to the five SphNet classes
default: null        # an id not listed below is an error (LabelMapError)
classes:
  ignore: [0, 7, 16, 21, 22, 23, 24, 25, 27, 29]
  vehicle: [1, 2, 4, 5, 6]
  person: [3]
  ground: [11, 12]
  man-made: [10, 13, 14, 15, 17, 18, 19, 20, 26, 28, 30]
  vegetation: [8, 9]
