# Probe layout for the calibration (results/calibration/README.md), not a default: the
# compact kitchen with a doorway at (6, 4) into the dining room, so the whole house is
# reachable from the kitchen.
name: kitchen_door
grid: |
  ####################
  #CCPP#.......#AAAA.#
  #.....S......#.....#
  #.....S......#...V.#
  #.TT....DDD..#.....#
  #######.DDD........#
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
start: [3, 3]
# Inclusive rectangle [x_min, y_min, x_max, y_max]; random_start draws among its floor
# cells that are reachable from `start`.
kitchen: [1, 1, 5, 4]
