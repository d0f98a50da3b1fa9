# Default layout for the six kitchen tasks: the 20 x 20 house with a compact, walled-off
# kitchen in its top-left corner (13 floor cells around cabinet, pan shelf, sink and stove).
# The rest of the house is drawn but out of reach. See shared/design/kitchen.md, "Calibration".
name: compact_kitchen
grid: |
  ####################
  #CCPP#.......#AAAA.#
  #.....S......#.....#
  #.....S......#...V.#
  #.TT..#.DDD..#.....#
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
