# The main job (scripts/main): the whole chapter-4 curriculum on the compact kitchen, one
# seed, for the tabular references of both agents (which learn every stage in minutes) and
# the neural agents on their efficient sets (the hierarchy's hrl_fast whose stages guard
# the old tasks' best stored ways, imprint each cycle's task's and, in joint stages, keep
# the other tasks' ways too, cap an unsolved task's tried actions below its untried ones
# and shorten every way they record in the world first, moving single
# steps and pairs of steps along the moves every task's transitions show, whose no-ops carry
# over the observations of their cell, whose collection walks to the nearest action left to
# try while a goal is unknown and the shortest known way to it once it is known, and whose
# joint stages give their cycles to the tasks still below the threshold, and whose cycles
# end by settling every way they keep, with margin steps ten times as strong, and which,
# once a stage's tasks meet the threshold, shortens every kept way once more, now also
# trying an action from cells one known move from where it was seen working, and settles
# them, and whose walks take a task's goal as known once any step the run has taken, for
# any task, reached it, and whose per-step updates with a new task (algorithm 3) run
# after every fourth collected step, and whose finishing pass settles the kept ways for up
# to 5,000 rounds: hrl_fast_settled_finish);
# the flat agent: dqn_main imprinting its best stored ways, shortened the same
# way, with the same cap, cells, both walks, goals from the known moves and finishing pass,
# which takes margin steps on the ways until each leads, whose learner counts a move seen
# at a cell as tried there whatever the facts and whose frontier walk walks those moves in
# states it never visited, and whose episodes end where nothing is left to try along any
# known way or where a fact the goal needs false looks permanent (lost goals), and whose
# updates in a lifelong stage run after every fourth step: dqn_main_lifelong_quarter_updates;
# each neural
# stage capped: the hierarchy at 40,000 environment steps (its 4.1.2 meets the threshold
# past 20,000 here; under other float arithmetic its make_pasta can come later: with MKL's
# compatible mode it had solved 67 of its 81 make_pasta episodes at 25,413 steps, short of
# 75 of the last 100, so the cap leaves room: docs/lab_notes.md, "Other float
# arithmetic"), the flat agent, whose steps
# cost about a quarter of the hierarchy's and whose make_omelette in 4.1.3 takes longest
# to find, at 60,000. A stage that meets its threshold stops there, so the caps decide
# the job's time only where a stage misses.
name: main
description: 'Whole curriculum, tabular references and efficient neural sets, one seed.'
seeds: [0]
agents: [hrl_table, dqn_table, hrl, dqn]
stages: ['4.1.1', '4.1.2', '4.1.3', '4.1.4', '4.1.5', '4.1.6']
hparams:
  hrl_table: hrl_table
  dqn_table: dqn_table
  hrl: hrl_fast_settled_finish
  dqn: dqn_main_lifelong_quarter_updates
max_steps: {hrl_table: 6e6, dqn_table: 6e6, hrl: 4e4, dqn: 6e4}
stop_at_threshold: true
stop_at_greedy: true   # a stage met in training goes on until greedy episodes solve it too
# a hierarchy's cycle ends its collection at the episode that meets the threshold, instead
# of collecting the rest of its N steps first
end_cycle_at_threshold: true
threshold: 75
eval_episodes: 20
usage_episodes: 5
usage_random_start: true
retrain_master_cycles: 1
