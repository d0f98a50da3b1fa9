# The tabular reference of the hierarchy (hrl_agent.learn.config.TableHRLConfig): the shape
# of algorithms 2 and 3 (per-task masters reset every cycle, K sub-policies, task-specific
# buffers, a remind block every R cycles) with optimistic tables instead of Q-networks.
# The sample-efficiency reference beside the planner's optimality reference; not the thesis.
agent: hrl_table
cycles: 3000
collect_steps: 2000
remind_every: 10
num_subpolicies: 3
reset_master_each_cycle: true
master_init: subpolicies
subpolicy_batch_by_k: true
relabel: true
replay_size: 20000
master:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
subpolicy:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
env:
  max_episode_steps: 1000
checkpoint:
  # every 100 cycles (200,000 steps): 4.1.3's tables make a checkpoint of about 86 MB, and
  # saving one every 10 cycles cost about half the stage's training time again
  # (results/cycle_end/table_save_every.json)
  save_every: 100
