# The thesis's experiments (chapter 4) with its hyperparameters (appendix B, tables B.1 and
# B.2) unchanged: budget C = 1e4 cycles (HRL) / episodes (DQN) per stage, threshold 75 of the
# last 100 episodes, three runs per experiment. On the open house: the layout on which the
# thesis DQN meets the make_pancakes threshold at the thesis's step count (4.2e5 +- 2.0e5 over
# three seeds against 5.0e5 +- 0.6e5; results/calibration/README.md). The compact kitchen
# of the other sets is about five times easier.
name: thesis
description: 'Chapter 4 as published: thesis_hrl / thesis_dqn, C = 1e4, rho = 75, 3 seeds, open house.'
seeds: [0, 1, 2]
agents: [hrl, dqn]
stages: ['4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
layout: open_house
hparams:
  hrl: thesis_hrl
  dqn: thesis_dqn
# No cap beyond the budget C of the hyperparameter sets.
max_steps: {hrl: null, dqn: null}
# Time and Steps measure the moment the threshold is reached; training stops there (the
# budget C is the limit for a stage that never reaches it).
stop_at_threshold: true
threshold: 75
eval_episodes: 100
usage_episodes: 100
usage_random_start: true
# Figure 4.8b: the master of clean_stove re-trained from scratch for one cycle (I_theta
# updates from its buffer, then N steps with the sub-policies frozen).
retrain_master_cycles: 1

