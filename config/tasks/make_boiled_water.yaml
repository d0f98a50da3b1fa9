# An example of a chore added after deployment: data only, built from the existing actions
# and facts. Load it with `World.load(extra_tasks=['make_boiled_water'])` or
# `gymnasium.make('KitchenSim-v0', task='make_boiled_water', extra_tasks=['make_boiled_water'])`.
tasks:
  make_boiled_water:
    id: 7
    description: a saucepan of boiling water, with the kitchen left safe
    goal: {has_boiling_water: true, saucepan_in_hand: true, item_cooked: false,
           cabinet_door_open: false, tap_open: false, fire_on: false}
    canonical:
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, turn_off_fire]]
