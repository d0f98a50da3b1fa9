"""ROS 2 node executing sub-policies: turns the master's choice into a primitive action."""

from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Float32MultiArray, Int32MultiArray

from hrl_agent.ros.checkpointed_node import CheckpointedNode
from hrl_agent.ros.graph_core import ExecutorCore
from kitchen_sim.ros import protocol as ri
from kitchen_sim.ros.lockstep import observation_array


class SubpolicyNode(CheckpointedNode):
    """Publishes ``[episode, step, a]`` once the observation and the choice ``k`` both arrived.

    With ``index`` -1 (the default) one node hosts all K sub-policies, so a sub-policy added
    by the trainer needs no new process; with ``index`` k it runs only sub-policy k, one node
    per box of figure 3.3 (start one per k, each named ``subpolicy_node_<k>``).

    :param policy_loader: ``path -> policy`` (tests inject small policies)
    :param index: default of the ``index`` parameter (a command-line override wins)
    """

    def __init__(self, policy_loader=None, index=-1, **kwargs):
        name = ri.SUBPOLICY_NODE if index < 0 else f'{ri.SUBPOLICY_NODE}_{index}'
        super().__init__(name, policy_loader, **kwargs)
        self.declare_parameter('index', index, ri.descriptor(
            'The sub-policy this node runs, or -1 for all of them.',
            integer_range=(-1, 30)))
        self.core = ExecutorCore(self.get_parameter('index').value)
        self.add_on_set_parameters_callback(self._index_validate_callback)
        self.add_post_set_parameters_callback(self._index_apply_callback)
        self.action_pub = self.create_publisher(Int32MultiArray, ri.ACTION_TOPIC,
                                                ri.LOCKSTEP_QOS)
        self.create_subscription(Float32MultiArray, ri.OBSERVATION_TOPIC,
                                 self.observation_callback, ri.LOCKSTEP_QOS)
        self.create_subscription(Int32MultiArray, ri.SUBPOLICY_TOPIC, self.choice_callback,
                                 ri.LOCKSTEP_QOS)

    def _index_validate_callback(self, params):
        for p in params:
            if p.name == 'index' and self.policy is not None \
                    and p.value >= self.policy.num_subpolicies:
                return SetParametersResult(
                    successful=False, reason=f'index {p.value} >= K = '
                    f'{self.policy.num_subpolicies} sub-policies in the checkpoint')
        return SetParametersResult(successful=True)

    def _index_apply_callback(self, params):
        for p in params:
            if p.name == 'index':
                self.core = ExecutorCore(p.value)

    def observation_callback(self, msg):
        """Keep the observation of the step being decided."""
        try:
            episode, step, values = ri.unpack_observation(msg)
        except ValueError as error:
            self.get_logger().error(f'malformed observation: {error}')
            return
        self._act(self.core.on_observation(episode, step, values))

    def choice_callback(self, msg):
        """Keep the master's choice of sub-policy for a step."""
        try:
            episode, step, k = ri.unpack_index(msg)
        except ValueError as error:
            self.get_logger().error(f'malformed sub-policy message: {error}')
            return
        self._act(self.core.on_choice(episode, step, k))

    def _act(self, ready):
        if ready is None:
            return
        episode, step, k, values = ready
        if self.policy is None:
            self.get_logger().warning('no checkpoint loaded: choice not answered',
                                      throttle_duration_sec=5.0)
            return
        if not 0 <= k < self.policy.num_subpolicies:
            self.get_logger().error(f'episode {episode} step {step}: sub-policy {k} outside '
                                    f'0..{self.policy.num_subpolicies - 1}: ignored')
            return
        action = self.policy.subpolicy_action(k, observation_array(values))
        self.action_pub.publish(ri.pack_index('action', episode, step, action))


def main(args=None):
    """Run a sub-policy executor node until interrupted."""
    ri.spin_node(SubpolicyNode, args)


if __name__ == '__main__':
    main()
