# A composite chore: the goals of two shipped tasks at once (make_tea and clean_stove, both
# leaving the kitchen safe). The canonical sequence is checked against the goal when the file
# loads. `kitchen_difficulty --task-file tea_and_clean_stove` lists its plan.
tasks:
  tea_and_clean_stove:
    id: 8
    description: tea made and the stove cleaned, the kitchen left safe
    goal: {all_of: [make_tea, clean_stove]}
    canonical:
      - [cabinet, [open_door, get_tea, get_cleaning_cloth, get_cleaning_product, close_door]]
      - [pan_shelf, [get_saucepan]]
      - [sink, [open_tap, fill, close_tap]]
      - [stove, [turn_on_fire, heat_up, add_and_mix, turn_off_fire, scrub, rinse_and_dry]]
