"""hrl_agent: the lifelong hierarchical agent of the thesis and its flat Q-learning baseline.

Rooms by role: ``learn`` (ROS-free learners and trainers), ``ros`` (the agent's nodes and the
graph bring-up; with ``kitchen_sim.ros`` the only code that imports rclpy) and ``lab``
(training command, experiments, report, benchmarks).
"""
