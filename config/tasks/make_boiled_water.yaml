# An example of a chore added after deployment: data only, built from the existing actions
# and facts. Load it with `World.load(extra_tasks=['make_boiled_water'])` or
# `gymnasium.make('KitchenSim-v0', task='make_boiled_water', extra_tasks=['make_boiled_water'])`.
# `all_of` takes the goal facts of fragments and tasks of any loaded file (here the shipped
# recipes' safe_kitchen: cabinet door closed, tap closed, fire off).
tasks:
  make_boiled_water:
    id: 7
    description: a saucepan of boiling water, with the kitchen left safe
    goal: {all_of: [safe_kitchen], has_boiling_water: true, saucepan_in_hand: true,
           item_cooked: false}
    canonical:
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, turn_off_fire]]
