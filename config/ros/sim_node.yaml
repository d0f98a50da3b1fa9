# Parameters of the simulator node (ros2 run kitchen_sim sim_node --ros-args --params-file ...).
/kitchen/sim_node:
  ros__parameters:
    task: make_tea              # name or id; applies at the next reset
    seed: 0                     # seed of the next episode (random_start)
    step_rate_hz: 0.0           # 0: step as soon as an action arrives; > 0: fixed rate
    auto_reset: true            # start the next episode when one ends (and one at start-up)
    random_start: false         # random free kitchen cell instead of the layout start
    republish_period_s: 0.2     # re-publish the pending observation after this long
    layout: compact_kitchen     # read-only
    max_episode_steps: 1000     # read-only
