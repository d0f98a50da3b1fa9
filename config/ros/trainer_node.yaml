# Parameters of the trainer node.
/kitchen/trainer_node:
  ros__parameters:
    agent: hrl                  # hrl | dqn
    hparams: smoke              # a name in config/hparams or a YAML path
    tasks: [make_tea, make_soup]
    new_task: ''                # a new task learnt after the tasks, with remind
    out_dir: runs/trainer_node  # checkpoint.pt lands here
    seed: 0
    checkpoint: ''              # checkpoint to start from ('' = from scratch)
    max_steps: 0                # steps per ~/train call; 0 = the set's budget
    stop_at_threshold: false
    stop_at_greedy: false       # with stop_at_threshold: wait for greedy episodes to solve
    end_cycle_at_threshold: false  # with stop_at_threshold: a cycle ends at the episode meeting it
