# The thesis's reported results (tables 4.1-4.6, mean +- std over 3 runs on V100 GPUs), as
# data for the report's side-by-side columns. Times in minutes (the thesis prints hh:mm),
# steps as numbers, accuracy in percent, retention as [retained, old tasks]. A null is a "-"
# in the thesis (threshold never reached). Values are cast by the reader (PyYAML reads some
# exponents as strings).
source: 'Thesis chapter 4, tables 4.1-4.6'
tables:
  '4.1.1':
    table: '4.1'
    title: 'Learning one task. Trained on make_pancakes'
    hrl: {time_min: [212, 3], steps: [4.88e+6, 1.3e+5], accuracy: 100, retention: null}
    dqn: {time_min: [34, 4], steps: [4.98e+5, 6.2e+4], accuracy: 100, retention: null}
  '4.1.2':
    table: '4.2'
    title: 'Learning two tasks. Trained on make_tea and make_pasta'
    hrl: {time_min: [263, 20], steps: [6.05e+6, 4.7e+5], accuracy: 100, retention: null}
    dqn: {time_min: [126, 99], steps: [1.79e+6, 1.5e+6], accuracy: 100, retention: null}
  '4.1.3':
    table: '4.3'
    title: 'Learning three tasks. Trained on make_tea, make_pasta and make_omelette'
    hrl: {time_min: [292, 41], steps: [6.77e+6, 7.8e+5], accuracy: 100, retention: null}
    dqn: {time_min: [98, 1], steps: [1.39e+6, 7.8e+4], accuracy: 100, retention: null}
  '4.1.4':
    table: '4.4'
    title: 'Learning a new task. Trained on make_soup (after 4.1.2)'
    hrl: {time_min: [68, 13], steps: [1.10e+6, 2.0e+5], accuracy: 100, retention: [2, 2]}
    dqn: {time_min: [33, 4], steps: [4.51e+5, 7.5e+4], accuracy: 100, retention: [2, 2]}
  '4.1.5':
    table: '4.5'
    title: 'Learning a new task. Trained on clean_stove (after 4.1.4)'
    hrl: {time_min: [84, 33], steps: [1.31e+6, 4.7e+5], accuracy: 100, retention: [3, 3]}
    dqn: {time_min: [35, 15], steps: [4.97e+5, 2.2e+5], accuracy: 100, retention: [3, 3]}
  '4.1.6':
    table: '4.6'
    title: 'Learning a new task. Trained on make_pancakes (after 4.1.5)'
    hrl: {time_min: [438, 93], steps: [6.58e+6, 1.2e+6], accuracy: 100, retention: [4, 4]}
    dqn: {time_min: null, steps: null, accuracy: 0, retention: [4, 4]}
