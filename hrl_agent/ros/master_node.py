"""ROS 2 node of the master policy: picks the sub-policy index for every observation."""

import json

from std_msgs.msg import Float32MultiArray, Int32MultiArray, String

from hrl_agent.learn.policy import task_id_of
from hrl_agent.ros.checkpointed_node import CheckpointedNode
from hrl_agent.ros.graph_core import sim_task_meanings, task_meaning_problem
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros.lockstep import observation_array


class MasterNode(CheckpointedNode):
    """Answers each observation ``[episode, step, obs]`` with ``[episode, step, k]``.

    The checkpoint holds one master per task; the task bits of the observation choose it,
    so this node needs no task input. A re-published observation is answered again (the
    answer is the same: the master is greedy), which lets a restarted executor catch up.
    It follows the simulator's task definitions (``tasks``) and does not answer for a task
    id whose goal differs from the checkpoint's.

    :param policy_loader: ``path -> policy`` (tests inject small policies)
    """

    def __init__(self, policy_loader=None, **kwargs):
        self.running_task_id = None  # the task of the last observation answered
        self.sim_tasks = {}          # task id -> (name, goal) in the simulator
        super().__init__(ri.MASTER_NODE, policy_loader, **kwargs)
        self.choice_pub = self.create_publisher(Int32MultiArray, ri.SUBPOLICY_TOPIC,
                                                ri.LOCKSTEP_QOS)
        self.create_subscription(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                 self.observation_callback, ri.LOCKSTEP_QOS)
        self.create_subscription(String, ri.TASKS_TOPIC, self.tasks_callback, ri.LATCHED_QOS)

    def tasks_callback(self, msg):
        """Keep the simulator's task definitions (a malformed message is logged and dropped)."""
        try:
            self.sim_tasks = sim_task_meanings(json.loads(msg.data))
        except ValueError as error:
            self.get_logger().error(f'tasks message dropped: {error}')

    def observation_callback(self, msg):
        """Publish the sub-policy index for this observation."""
        try:
            episode, step, values = ri.unpack_observation(msg)
        except ValueError as error:
            self.get_logger().error(f'malformed observation: {error}')
            return
        if self.policy is None:
            self.get_logger().warning('no checkpoint loaded: observation not answered',
                                      throttle_duration_sec=5.0)
            return
        try:
            obs = observation_array(values)
            problem = task_meaning_problem(self.sim_tasks, self.policy, task_id_of(obs))
            if problem is not None:
                raise ValueError(problem)
            k = self.policy.master_action(obs, step)  # step: a committing master holds k
        except ValueError as error:
            self.get_logger().error(f'episode {episode} step {step}: {error}',
                                    throttle_duration_sec=1.0)
            return
        self.running_task_id = task_id_of(values)
        self.choice_pub.publish(ri.pack_index('subpolicy', episode, step, k))

    def policy_problem(self, policy):
        """A checkpoint without a master for the task the rollout is running is refused."""
        task = self.running_task_id
        if task is not None and task not in policy.task_ids:
            return (f'checkpoint has no master for the running task id {task} (masters: '
                    f'{list(policy.task_ids)}); keeping the current one')
        return None


def main(args=None):
    """Run the master node until interrupted."""
    ri.spin_node(MasterNode, args)


if __name__ == '__main__':
    main()
