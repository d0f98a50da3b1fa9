# The open house of shared/design/kitchen.md: every floor cell connected, kitchen along
# the top wall, start at (8, 5). Kept for generalisation experiments.
name: open_house
grid: |
  ####################
  #CC.PP.SS.TT.#AAAA.#
  #............#.....#
  #............#...V.#
  #...DDD......#.....#
  #...DDD............#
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
start: [8, 5]
kitchen: [1, 1, 12, 6]
