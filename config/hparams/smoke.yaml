# Tiny networks and budgets for tests and quick checks. One section per agent kind:
# load_hparams('smoke', 'hrl') reads `hrl`, load_hparams('smoke', 'dqn') reads `dqn`.
hrl:
  torch_threads: 1
  cycles: 4
  collect_steps: 100
  remind_every: 2
  master_updates: 20
  subpolicy_updates: 20
  num_subpolicies: 2
  new_task_subpolicy_eps_decay: 1e3
  master:
    hidden_sizes: [16]
    learning_rate: 1e-2
    batch_size: 8
    target_update: 5
    buffer_size: 100
    eps_decay: 50
    learning_starts: 8
  subpolicy:
    hidden_sizes: [16]
    learning_rate: 1e-3
    batch_size: 8
    target_update: 10
    buffer_size: 1e3
    eps_decay: 1e3
    learning_starts: 8
  env:
    max_episode_steps: 60
dqn:
  torch_threads: 1
  episodes: 6
  q:
    hidden_sizes: [16]
    learning_rate: 1e-3
    batch_size: 8
    target_update: 10
    buffer_size: 200
    eps_decay: 200
    learning_starts: 16
  env:
    max_episode_steps: 60
  checkpoint:
    full_replay_every: 3
