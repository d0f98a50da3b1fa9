# The tabular references on the whole curriculum, three seeds, compact kitchen: the data
# behind the README's forward-transfer and retention figures (each new task's steps in
# 4.1.4-4.1.6 against the same learner on that task alone, results/competence).
name: reference
description: 'Tabular references, whole curriculum, seeds 0-2.'
seeds: [0, 1, 2]
agents: [hrl_table, dqn_table]
stages: ['4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
hparams:
  hrl_table: hrl_table
  dqn_table: dqn_table
max_steps: {hrl_table: 6e6, dqn_table: 6e6}
stop_at_threshold: true
threshold: 75
eval_episodes: 20
usage_episodes: 5
usage_random_start: true
retrain_master_cycles: 1
