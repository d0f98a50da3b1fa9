# Table B.1 of the thesis: the hierarchical agent (algorithms 2 and 3).
# Keys are the fields of hrl_agent.learn.config.HRLConfig; settings the thesis does not give are
# marked "not in B.1" with the choice made.
agent: hrl
cycles: 1e4                        # C
collect_steps: 2000                # N
remind_every: 10                   # R
success_threshold: 0.75            # rho
master_updates: 500                # I_theta
subpolicy_updates: 500             # I_phi
new_task_subpolicy_eps_decay: 5e5  # eps_decay(phi), algorithm 3
num_subpolicies: 3                 # K (not in B.1; section 4.1.1 uses three)
reset_master_each_cycle: true
master_eps_since_reset: true       # not in B.1: see docs/agents.md
subpolicy_batch_by_k: false        # not in B.1: see docs/agents.md
remind_shared_batch: false         # not in B.1: see docs/agents.md
finish_episode: false              # not in B.1: see docs/agents.md
master:                            # theta
  hidden_sizes: [1000, 500]        # MLP (theta): 2 layers 1000/500
  learning_rate: 1e-2              # alpha(theta)
  gamma: 0.9                       # gamma(theta)
  batch_size: 32
  target_update: 20                # Q-net target update (theta)
  buffer_size: 2000                # ER_theta
  eps_start: 1
  eps_end: 0.1
  eps_decay: 450
  learning_starts: 32              # not in B.1
  loss: mse                        # eq. 2.19
  optimizer: adam                  # not in B.1
subpolicy:                         # every phi_k
  hidden_sizes: [1000, 500]        # MLPs (phi_k): 2 layers 1000/500
  learning_rate: 2.5e-4            # alpha(phi)
  gamma: 0.9                       # gamma(phi)
  batch_size: 32
  target_update: 1000              # Q-net target update (phi)
  buffer_size: 1e5                 # ER_phi
  eps_start: 1
  eps_end: 0.1
  eps_decay: 1e7                   # eps_decay(phi), algorithm 2
  learning_starts: 32              # not in B.1
  loss: mse
  optimizer: adam
env:
  layout: compact_kitchen
  random_start: false
  max_episode_steps: 1000
checkpoint:
  save_every: 1
