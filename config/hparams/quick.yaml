# The `quick` experiment profile (config/experiments/quick.yaml): the whole chapter-4
# curriculum, both agents, in minutes on two CPU cores. Small networks, short cycles and
# episodes, tiny budgets: it exercises every stage, the checkpoint hand-over between stages,
# the remind block, evaluation and the report; it is not expected to learn the tasks.
# One section per agent kind (load_hparams('quick', 'hrl') reads `hrl`).
hrl:
  cycles: 6
  collect_steps: 200
  remind_every: 2
  master_updates: 20
  subpolicy_updates: 20
  num_subpolicies: 3
  new_task_subpolicy_eps_decay: 2e3
  torch_threads: 1
  master:
    hidden_sizes: [64, 32]
    learning_rate: 1e-2
    gamma: 0.9
    target_update: 20
    buffer_size: 2000
    eps_decay: 450
  subpolicy:
    hidden_sizes: [64, 32]
    learning_rate: 1e-3
    gamma: 0.9
    target_update: 100
    buffer_size: 5e3
    eps_decay: 5e3
    learning_starts: 64
  env:
    max_episode_steps: 200
  checkpoint:
    save_every: 2
dqn:
  episodes: 8
  torch_threads: 1
  q:
    hidden_sizes: [64, 32]
    learning_rate: 1e-3
    gamma: 0.85
    target_update: 100
    buffer_size: 5e3
    eps_decay: 2e3
    learning_starts: 64
  env:
    max_episode_steps: 200
  checkpoint:
    save_every: 4
    full_replay_every: 3
