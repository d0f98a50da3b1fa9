"""The simulator's ROS 2 side: the graph's protocol, the lockstep core and ``sim_node``.

Only ``protocol`` and ``sim_node`` import rclpy; ``lockstep`` is ROS-free.
"""
