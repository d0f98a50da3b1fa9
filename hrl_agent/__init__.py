"""hrl_agent: the lifelong hierarchical agent of the thesis and its flat Q-learning baseline.

ROS-free: networks, replay, agents, trainers, metrics and checkpoints. The ROS nodes and the
command line build on ``hrl_agent.trainer.build_trainer`` and ``hrl_agent.policy.load_policy``.
"""
