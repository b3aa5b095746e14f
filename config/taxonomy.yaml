# Class taxonomy, as data. Algorithms look classes up here by name or id; none hard-codes them.
#
# `classes`: OccuFly's taxonomy with its own non-contiguous ids. Label PNGs on disk are single-channel
# 8-bit images of these ids; 0 is unlabeled (ignored in training and evaluation).
# `segfly`: the SegFly 15-class mapping applied at export and evaluation (paper, section 5.2): rare
# classes merge into ground obstacle, dynamic or thin ones become unlabeled. Ids keep their values.
classes:
  - {id: 0,  name: unlabeled,       color: [0, 0, 0]}
  - {id: 1,  name: road,            color: [128, 0, 128]}
  - {id: 2,  name: walkway,         color: [204, 163, 72]}
  - {id: 3,  name: dirt,            color: [128, 0, 0]}
  - {id: 4,  name: gravel,          color: [192, 192, 192]}
  - {id: 5,  name: rock,            color: [246, 120, 40]}
  - {id: 6,  name: grass,           color: [0, 255, 0]}
  - {id: 7,  name: vegetation,      color: [112, 148, 32]}
  - {id: 8,  name: tree,            color: [64, 64, 0]}
  - {id: 9,  name: ground_obstacle, color: [255, 255, 0]}
  - {id: 11, name: person,          color: [255, 16, 255]}
  - {id: 12, name: bicycle,         color: [255, 204, 153]}
  - {id: 13, name: vehicle,         color: [0, 128, 128]}
  - {id: 14, name: water,           color: [0, 0, 255]}
  - {id: 16, name: building,        color: [255, 0, 0]}
  - {id: 17, name: roof,            color: [64, 160, 120]}
  - {id: 21, name: cable,           color: [255, 160, 0]}
  - {id: 22, name: cable_tower,     color: [106, 0, 255]}
  - {id: 33, name: parking_lot,     color: [128, 64, 128]}
  - {id: 34, name: construction,    color: [240, 120, 120]}
  - {id: 35, name: crane,           color: [255, 255, 128]}
  - {id: 36, name: truck,           color: [128, 128, 64]}

unlabeled: unlabeled

segfly:
  merge:          # source class -> target class
    rock: ground_obstacle
    cable_tower: ground_obstacle
  ignore: [person, bicycle, cable, crane]   # -> unlabeled

# OccuFly's class frequencies (% of points), the lifting's default tie-break prior (lift.class_prior:
# occufly; the more frequent class wins a tie). Source: the SegFly paper's LaTeX source, the
# \<class>@occuflyfreq macros (segfly-paper.tex, lines 61-82), copied once; OccuFly's flying animals
# (0.0001) has no class here.
occufly_frequency_pct:
  road: 0.9377
  walkway: 1.0560
  dirt: 1.2102
  gravel: 0.7960
  rock: 0.0210
  grass: 4.1978
  vegetation: 2.3234
  tree: 6.8357
  ground_obstacle: 1.7566
  person: 0.0002
  bicycle: 0.0046
  vehicle: 0.5195
  water: 1.1322
  building: 75.7457
  roof: 1.7417
  cable: 0.0017
  cable_tower: 0.0040
  parking_lot: 1.4349
  construction: 0.1689
  crane: 0.0052
  truck: 0.1067
