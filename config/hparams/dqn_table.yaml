# The tabular reference of the flat baseline (hrl_agent.learn.config.TableDQNConfig): the
# loop of algorithm 4 (one uniformly sampled task per episode) with one optimistic table,
# a Q-learning update per step, a backward sweep per episode and cross-task relabelling.
agent: dqn_table
episodes: 1e5
relabel: true
q:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 200
