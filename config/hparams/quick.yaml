# The `quick` experiment profile (config/experiments/quick.yaml): the whole chapter-4
# curriculum, both agents, in about a minute on two CPU cores. Small networks, a slow
# exploration decay and 1000-step episodes (under which a longer single-stage DQN run starts
# to learn clean_stove, see docs/experiments.md), with smoke-sized budgets: the profile
# exercises every stage, the checkpoint hand-over, the remind block, evaluation and the
# report; with these budgets it does not learn the tasks.
# One section per agent kind (load_hparams('quick', 'hrl') reads `hrl`).
hrl:
  cycles: 6
  collect_steps: 200
  remind_every: 2
  master_updates: 20
  subpolicy_updates: 20
  num_subpolicies: 3
  new_task_subpolicy_eps_decay: 3e4
  torch_threads: 1
  master:
    hidden_sizes: [64, 64]
    learning_rate: 1e-2
    gamma: 0.9
    target_update: 20
    buffer_size: 2000
    eps_decay: 450
  subpolicy:
    hidden_sizes: [64, 64]
    learning_rate: 1e-3
    gamma: 0.99
    target_update: 250
    buffer_size: 3e4
    eps_decay: 3e4
    learning_starts: 500
  env:
    max_episode_steps: 1000
  checkpoint:
    save_every: 2
dqn:
  # The budget is the profile's max_steps (config/experiments/quick.yaml); C is only a bound,
  # so `hrl_train --agent dqn --hparams quick --max-steps N` trains a stage for longer.
  episodes: 1e4
  torch_threads: 1
  q:
    hidden_sizes: [64, 64]
    learning_rate: 1e-3
    gamma: 0.99
    target_update: 250
    buffer_size: 3e4
    eps_end: 0.1
    eps_decay: 3e4
    learning_starts: 500
  env:
    max_episode_steps: 1000
  checkpoint:
    save_every: 4
    full_replay_every: 3
