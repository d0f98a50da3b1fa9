"""The agent's ROS 2 nodes (master, sub-policy executor, trainer) and the graph bring-up."""
