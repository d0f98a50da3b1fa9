# Probe layout for the calibration (results/calibration/README.md), not a default: a wider
# walled-off kitchen of 22 floor cells.
name: kitchen22
grid: |
  ####################
  #CC.PP..#....#AAAA.#
  #.......S....#.....#
  #.......S....#...V.#
  #..TT...#DD..#.....#
  #########DD........#
  #............#..EE.#
  ######.#######.....#
  #.............#....#
  #.............######
  ###.######.#########
  #HH...#............#
  #HH...#..BBB.......#
  #.....#..BBB.......#
  #W....#..BBB.....RR#
  #.....#..........RR#
  #..LL.#............#
  #.....#.....NN.....#
  #.....#............#
  ####################
legend:
  '#': wall
  '.': floor
  C: cabinet
  P: pan_shelf
  S: sink
  T: stove
  D: dining_table
  A: sofa
  V: tv
  E: armchair
  H: bathtub
  W: toilet
  L: washbasin
  B: bed
  R: wardrobe
  N: desk
start: [4, 3]
# Inclusive rectangle [x_min, y_min, x_max, y_max]; random_start draws among its floor
# cells that are reachable from `start`.
kitchen: [1, 1, 7, 4]
