"""A node that acts with a policy checkpoint and swaps it for a newer one at run time."""

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from hrl_agent.ros.graph_core import load_checked
from kitchen_sim.ros.protocol import CHECKPOINT_QOS, CHECKPOINT_TOPIC, descriptor, NAMESPACE, \
    to_json


class CheckpointedNode(Node):
    """A node that acts with a policy checkpoint and reloads it without a restart.

    It declares the ``checkpoint`` parameter (setting it loads the file; a file that is
    missing or unreadable is rejected with the reason), serves ``~/reload`` (std_srvs/Trigger:
    read the file again) and follows ``checkpoint_updated`` (a new path from the trainer).

    :param name: node name
    :param policy_loader: ``path -> policy``; default ``hrl_agent.learn.policy.load_policy``
    """

    def __init__(self, name, policy_loader=None, **kwargs):
        kwargs.setdefault('namespace', NAMESPACE)
        super().__init__(name, **kwargs)
        self._loader = policy_loader
        self.policy = None
        self._candidate = None
        self.declare_parameter('checkpoint', '', descriptor(
            'Policy checkpoint file; setting it loads the file (rejected if it cannot).'))
        path = self.get_parameter('checkpoint').value
        if path:
            try:
                self.policy = load_checked(path, self._loader)
                self.get_logger().info(f'loaded checkpoint {path}')
            except ValueError as error:
                self.get_logger().error(f'{error}; waiting for a valid checkpoint')
        self.add_on_set_parameters_callback(self._checkpoint_validate_callback)
        self.add_post_set_parameters_callback(self._checkpoint_apply_callback)
        self.create_service(Trigger, '~/reload', self.reload_callback)
        self.create_subscription(String, CHECKPOINT_TOPIC, self.checkpoint_updated_callback,
                                 CHECKPOINT_QOS)

    def _checkpoint_validate_callback(self, params):
        for p in params:
            if p.name == 'checkpoint':
                # an empty path would unload the policy and stall the rollout; a latched ''
                # on checkpoint_updated would do the same to every node started later
                try:
                    candidate = load_checked(p.value, self._loader)
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
                problem = self.policy_problem(candidate)
                if problem is not None:
                    return SetParametersResult(successful=False, reason=problem)
                self._candidate = candidate
        return SetParametersResult(successful=True)

    def policy_problem(self, policy):
        """Why this node cannot switch to ``policy`` now, or None (hook for subclasses)."""
        return None

    def _checkpoint_apply_callback(self, params):
        for p in params:
            if p.name == 'checkpoint':
                self.policy, self._candidate = self._candidate, None
                self.on_policy_changed()
                self.get_logger().info(f'now acting with checkpoint {p.value!r}')

    def on_policy_changed(self):
        """Hook for subclasses: ``self.policy`` was replaced."""

    def reload_callback(self, request, response):
        """Read the checkpoint file again; on failure keep the weights in use."""
        path = self.get_parameter('checkpoint').value
        try:
            policy = load_checked(path, self._loader)
            problem = self.policy_problem(policy)
            if problem is not None:
                raise ValueError(problem)
        except ValueError as error:
            response.success = False
            response.message = f'{error}; ' + ('still acting with the previous weights'
                                               if self.policy is not None else
                                               'no policy loaded')
            return response
        self.policy = policy
        self.on_policy_changed()
        response.success = True
        response.message = to_json({'checkpoint': path,
                                    'num_subpolicies': self.policy.num_subpolicies})
        return response

    def checkpoint_updated_callback(self, msg):
        """Switch to the checkpoint the trainer just saved."""
        result = self.set_parameters([Parameter('checkpoint', Parameter.Type.STRING,
                                                msg.data)])[0]
        if not result.successful:
            self.get_logger().error(f'checkpoint_updated {msg.data!r} refused: {result.reason}')
