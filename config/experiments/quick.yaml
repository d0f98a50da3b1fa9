# The whole curriculum, both agents, in a few minutes on two CPU cores: small networks,
# short cycles, a tiny budget (HRL: 6 cycles of 200 steps; DQN: max_steps 2000 per stage).
# It exercises every stage, checkpoint hand-over, the remind block, evaluation and the
# report; it does not learn the tasks (expect "-" for Time and Steps and 0 % accuracy; the
# algorithms need far more steps, see docs/experiments.md). CI's smoke run; its sets are the
# neural half of the main job (config/experiments/main.yaml).
name: quick
description: 'Smoke-sized curriculum: every stage and the report, minutes on 2 cores.'
seeds: [0, 1]
agents: [hrl, dqn]
stages: ['4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
hparams:
  hrl: quick
  dqn: quick
max_steps: {hrl: null, dqn: 2000}
stop_at_threshold: true
threshold: 75
eval_episodes: 5
usage_episodes: 5
usage_random_start: true
retrain_master_cycles: 1

