"""The lab: the training command, the chapter-4 experiments, their report, the benchmarks."""
