# The five classes of the SphNet paper (ids as in the original SphNet code), sphnet's default taxonomy.
# Class 0 (ignore) holds unlabelled points, noise and what none of the five fits: losses and metrics skip it.
name: sphnet5
description: the five shared classes of the SphNet paper (vehicle, person, ground, man-made, vegetation)
classes:                            # in id order; the first is the ignore class (id 0)
  - {name: ignore, color: [0, 0, 0]}
  - {name: vehicle, color: [100, 150, 245]}     # blue
  - {name: person, color: [255, 30, 30]}        # red
  - {name: ground, color: [255, 0, 255]}        # magenta
  - {name: man-made, color: [255, 200, 0]}      # amber
  - {name: vegetation, color: [0, 175, 0]}      # green
aliases: {manmade: man-made, noise: ignore, living: person}
