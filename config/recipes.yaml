# Rules of the kitchen world: what each non-move action needs and does, and what each
# task's goal is. Interpreted by kitchen_sim/rules.py; a new task is a new entry under
# `tasks`, with no code change.
#
# A rule variant:  at: <appliance the robot must stand next to>
#                  requires: {fact: bool, ...}      all must hold
#                  requires_any: [fact, ...]        at least one must be true (optional)
#                  unless: {fact: bool, ...}        not applicable when all of these hold
#                  sets: {fact: bool, ...}          written after the transfers
#                  transfer: {src_fact: dst_fact}   for every true src: src := false, dst := true
# The variants of one action must exclude each other (for every pair, some fact is required
# true by one and false by the other, or one requires all of the other's `unless`), so at most
# one can apply; an action whose matching variant changes nothing, or with no matching variant,
# is inadequate. Facts are the 22 observed flags (kitchen_sim/vocabulary.py) plus any hidden
# facts a file declares under `hidden_facts`; these rules declare none, so the observation is
# the whole world state.
#
# Both vessels show their content through the flags (the frying pan: see `whisk`). The saucepan,
# by (saucepan_in_hand, saucepan_full, has_boiling_water, item_cooked, pasta_drained):
#   not taken 0 0 0 0 0 | empty 1 0 0 0 0 | water 1 1 0 0 0 | boiling water 1 1 1 0 0
#   tea 1 1 1 1 0 | pasta in boiling water 0 1 1 0 0 | pasta cooked 0 1 1 1 0
#   drained pasta 1 0 0 1 1 | with sauce 0 0 0 1 1 | soup 0 1 0 0 0 | soup heated 0 1 0 1 0
# where saucepan_in_hand false with something in it means it stands on the stove.
version: 1

actions:
  open_door:
    - {at: cabinet, requires: {cabinet_door_open: false}, sets: {cabinet_door_open: true}}
  close_door:
    - {at: cabinet, requires: {cabinet_door_open: true}, sets: {cabinet_door_open: false}}
  open_tap:
    - {at: sink, requires: {tap_open: false}, sets: {tap_open: true}}
  close_tap:
    - {at: sink, requires: {tap_open: true}, sets: {tap_open: false}}
  fill:
    - at: sink
      requires: {tap_open: true, saucepan_in_hand: true, saucepan_full: false,
                 item_cooked: false}
      sets: {saucepan_full: true}
  add_and_mix:
    # A whisked bowl in hand is always poured first; the saucepan variants wait until it is.
    - at: stove   # the whisked bowl into the frying pan, which goes onto the stove
      requires: {frying_pan_in_hand: true, whisked: true, heated_up: false}
      sets: {frying_pan_in_hand: false}
    - at: stove   # tea into boiling water in hand (tea goes in first when pasta is held too)
      requires: {has_tea: true, saucepan_in_hand: true, has_boiling_water: true,
                 item_cooked: false}
      unless: &bowl_ready {frying_pan_in_hand: true, whisked: true, heated_up: false}
      sets: {has_tea: false, item_cooked: true}
    - at: stove   # pasta into boiling water; the saucepan goes onto the stove
      requires: {has_pasta: true, has_tea: false, saucepan_in_hand: true,
                 has_boiling_water: true, item_cooked: false}
      unless: *bowl_ready
      sets: {has_pasta: false, saucepan_in_hand: false}
    - at: stove   # sauce onto the drained pasta; the saucepan goes onto the stove
      requires: {has_sauce: true, saucepan_in_hand: true, pasta_drained: true,
                 has_boiling_water: false, item_cooked: true}
      unless: *bowl_ready
      sets: {has_sauce: false, saucepan_in_hand: false}
    - at: stove   # soup into the empty saucepan; it goes onto the stove
      requires: {has_soup_jar: true, saucepan_in_hand: true, saucepan_full: false,
                 has_boiling_water: false, item_cooked: false}
      unless: *bowl_ready
      sets: {has_soup_jar: false, saucepan_full: true, saucepan_in_hand: false}
  turn_on_fire:
    - {at: stove, requires: {fire_on: false}, sets: {fire_on: true}}
  turn_off_fire:
    - {at: stove, requires: {fire_on: true}, sets: {fire_on: false}}
  heat_up:
    # Batter in the frying pan on the stove takes the heat first. heated_up belongs to the
    # frying pan alone, so the observation tells its every stage apart.
    - at: stove   # heat the batter
      requires: {fire_on: true, whisked: true, frying_pan_in_hand: false, heated_up: false}
      sets: {heated_up: true}
    - at: stove   # boil the water in hand
      requires: {fire_on: true, saucepan_in_hand: true, saucepan_full: true,
                 has_boiling_water: false}
      unless: &batter_on_stove {whisked: true, frying_pan_in_hand: false, heated_up: false}
      sets: {has_boiling_water: true}
    - at: stove   # cook the pasta in the saucepan on the stove
      requires: {fire_on: true, saucepan_in_hand: false, saucepan_full: true,
                 has_boiling_water: true, item_cooked: false}
      unless: *batter_on_stove
      sets: {item_cooked: true}
    - at: stove   # heat the soup in the saucepan on the stove
      requires: {fire_on: true, saucepan_in_hand: false, saucepan_full: true,
                 has_boiling_water: false, item_cooked: false}
      unless: *batter_on_stove
      sets: {item_cooked: true}
  drain:
    - at: sink
      # the cooked pasta from the stove, drained at the sink, back in hand
      requires: {saucepan_in_hand: false, has_boiling_water: true, item_cooked: true}
      sets: {pasta_drained: true, has_boiling_water: false, saucepan_full: false,
             saucepan_in_hand: true}
  scrub:
    - at: stove
      requires: {has_cleaning_cloth: true, has_cleaning_product: true, fire_on: false,
                 stove_cleaned: false}
      sets: {stove_cleaned: true}
  rinse_and_dry:
    - {at: stove, requires: {stove_cleaned: true, rinsed: false}, sets: {rinsed: true}}
  get_saucepan:
    # not while it stands on the stove (something in it, or the sauced pasta)
    - at: pan_shelf
      requires: {saucepan_in_hand: false, saucepan_full: false, pasta_drained: false}
      sets: {saucepan_in_hand: true}
  get_frying_pan:   # not while it stands on the stove with the batter (whisked, not in hand)
    - at: pan_shelf
      requires: {frying_pan_in_hand: false, whisked: false}
      sets: {frying_pan_in_hand: true}
  get_tea:
    - {at: cabinet, requires: {cabinet_door_open: true, has_tea: false}, sets: {has_tea: true}}
  get_soup_jar:
    - at: cabinet
      requires: {cabinet_door_open: true, has_soup_jar: false}
      sets: {has_soup_jar: true}
  get_pasta:
    - {at: cabinet, requires: {cabinet_door_open: true, has_pasta: false}, sets: {has_pasta: true}}
  get_sauce:
    - {at: cabinet, requires: {cabinet_door_open: true, has_sauce: false}, sets: {has_sauce: true}}
  get_cleaning_cloth:
    - at: cabinet
      requires: {cabinet_door_open: true, has_cleaning_cloth: false}
      sets: {has_cleaning_cloth: true}
  get_cleaning_product:
    - at: cabinet
      requires: {cabinet_door_open: true, has_cleaning_product: false}
      sets: {has_cleaning_product: true}
  get_eggs:
    - at: cabinet   # into the bowl, before whisking
      requires: {cabinet_door_open: true, has_eggs: false, whisked: false}
      sets: {has_eggs: true}
    - at: cabinet   # the bowl was whisked but not poured: it needs whisking again
      requires: {cabinet_door_open: true, has_eggs: false, whisked: true,
                 frying_pan_in_hand: true, heated_up: false}
      sets: {has_eggs: true, whisked: false}
    - at: cabinet   # straight into the batter on the stove, before it is flipped
      requires: {cabinet_door_open: true, has_eggs: false, whisked: true,
                 frying_pan_in_hand: false}
      sets: {has_eggs: true}
  get_milk:
    - at: cabinet   # into the bowl, before whisking
      requires: {cabinet_door_open: true, has_milk: false, whisked: false}
      sets: {has_milk: true}
    - at: cabinet   # the bowl was whisked but not poured: it needs whisking again
      requires: {cabinet_door_open: true, has_milk: false, whisked: true,
                 frying_pan_in_hand: true, heated_up: false}
      sets: {has_milk: true, whisked: false}
    - at: cabinet   # straight into the batter on the stove, before it is flipped
      requires: {cabinet_door_open: true, has_milk: false, whisked: true,
                 frying_pan_in_hand: false}
      sets: {has_milk: true}
  get_pancake_mix:
    - at: cabinet   # into the bowl, before whisking
      requires: {cabinet_door_open: true, has_pancake_mix: false, whisked: false}
      sets: {has_pancake_mix: true}
    - at: cabinet   # the bowl was whisked but not poured: it needs whisking again
      requires: {cabinet_door_open: true, has_pancake_mix: false, whisked: true,
                 frying_pan_in_hand: true, heated_up: false}
      sets: {has_pancake_mix: true, whisked: false}
    - at: cabinet   # straight into the batter on the stove, before it is flipped
      requires: {cabinet_door_open: true, has_pancake_mix: false, whisked: true,
                 frying_pan_in_hand: false}
      sets: {has_pancake_mix: true}
  whisk:
    # The batter is visible at every stage: has_eggs, has_milk and has_pancake_mix say what is
    # in it from the fetch to the plate (nothing takes them out), whisked that it is batter,
    # frying_pan_in_hand false that it is in the pan on the stove, heated_up that it has been
    # heated, and the frying pan back in hand after that, that it is flipped. An ingredient
    # fetched after the pour goes into the batter until it is flipped, so a bowl poured too
    # early is no dead end.
    - at: pan_shelf
      requires: {whisked: false, frying_pan_in_hand: true}
      requires_any: [has_eggs, has_milk, has_pancake_mix]
      sets: {whisked: true}
  flip:   # the robot lifts the frying pan off the stove to flip the pancake
    - at: stove
      requires: {whisked: true, frying_pan_in_hand: false, heated_up: true}
      sets: {frying_pan_in_hand: true}

# Goal fragments shared by several tasks (merged into goals with YAML's `<<: *name`).
fragments:
  safe_kitchen: &safe_kitchen {cabinet_door_open: false, tap_open: false, fire_on: false}
  flipped: &flipped {whisked: true, heated_up: true, frying_pan_in_hand: true}

tasks:
  clean_stove:
    id: 1
    goal: {<<: *safe_kitchen, stove_cleaned: true, rinsed: true}
    canonical:
      - [cabinet, [open_door, get_cleaning_cloth, get_cleaning_product, close_door]]
      - [stove, [scrub, rinse_and_dry]]
  make_tea:
    id: 2
    goal: {<<: *safe_kitchen, saucepan_in_hand: true, has_boiling_water: true,
           item_cooked: true}
    canonical:
      - [cabinet, [open_door, get_tea, close_door]]
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, add_and_mix, turn_off_fire]]
  make_soup:
    id: 3
    goal: {<<: *safe_kitchen, saucepan_in_hand: false, saucepan_full: true,
           has_boiling_water: false, item_cooked: true}
    canonical:
      - [cabinet, [open_door, get_soup_jar, close_door]]
      - [pan_shelf, [get_saucepan]]
      - [stove, [turn_on_fire, add_and_mix, heat_up, turn_off_fire]]
  make_pasta:
    id: 4
    goal: {<<: *safe_kitchen, pasta_drained: true, saucepan_in_hand: false}
    canonical:
      - [cabinet, [open_door, get_pasta, get_sauce, close_door]]
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, add_and_mix, heat_up, turn_off_fire]]
      - [sink, [drain]]
      - [stove, [add_and_mix]]
  make_omelette:
    id: 5
    goal: {<<: [*safe_kitchen, *flipped], has_eggs: true, has_milk: false,
           has_pancake_mix: false}
    canonical:
      - [cabinet, [open_door, get_eggs, close_door]]
      - [pan_shelf, [get_frying_pan, whisk]]
      - [stove, [turn_on_fire, add_and_mix, heat_up, flip, turn_off_fire]]
  make_pancakes:
    id: 6
    goal: {<<: [*safe_kitchen, *flipped], has_eggs: true, has_milk: true,
           has_pancake_mix: true}
    canonical:
      - [cabinet, [open_door, get_pancake_mix, get_milk, get_eggs, close_door]]
      - [pan_shelf, [get_frying_pan, whisk]]
      - [stove, [turn_on_fire, add_and_mix, heat_up, flip, turn_off_fire]]
