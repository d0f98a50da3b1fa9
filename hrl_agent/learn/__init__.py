"""The ROS-free learners: networks, replay, agents, trainers, metrics, checkpoints, policies.

Entry points: ``trainers.build_trainer`` (training) and ``policy.load_policy`` (acting).
"""
