"""Discovery stays on this host unless the user widens it, in every executable."""

import importlib
import os

import pytest
import rclpy

from kitchen_sim.ros import protocol

VARIABLE = protocol.DISCOVERY_RANGE_VARIABLE
NODE_MODULES = ['kitchen_sim.ros.sim_node', 'hrl_agent.ros.master_node',
                'hrl_agent.ros.subpolicy_node', 'hrl_agent.ros.trainer_node']


class Reached(Exception):
    """rclpy.init was reached (with the environment it would have seen)."""


def test_localhost_unless_widened():
    assert protocol.localhost_unless_widened({}) == 'LOCALHOST'
    assert protocol.localhost_unless_widened({VARIABLE: 'SUBNET'}) == 'SUBNET'


@pytest.mark.parametrize('name', NODE_MODULES)
def test_every_node_executable_limits_discovery_before_rclpy_init(name, monkeypatch):
    module = importlib.import_module(name)
    monkeypatch.delenv(VARIABLE, raising=False)
    seen = []

    def init(**kwargs):
        seen.append(os.environ.get(VARIABLE))
        raise Reached

    monkeypatch.setattr(rclpy, 'init', init)
    with pytest.raises(Reached):
        module.main([])
    assert seen == ['LOCALHOST']


@pytest.mark.parametrize('name', NODE_MODULES)
def test_a_users_range_is_kept(name, monkeypatch):
    module = importlib.import_module(name)
    monkeypatch.setenv(VARIABLE, 'SUBNET')
    monkeypatch.setattr(rclpy, 'init', lambda **kwargs: (_ for _ in ()).throw(Reached))
    with pytest.raises(Reached):
        module.main([])
    assert os.environ[VARIABLE] == 'SUBNET'


def test_rollout_limits_discovery_before_anything(monkeypatch):
    from hrl_agent.ros import rollout_graph
    monkeypatch.delenv(VARIABLE, raising=False)
    with pytest.raises(SystemExit):
        rollout_graph.main(['--episodes', '0'])  # refused by the parser, after the setting
    assert os.environ[VARIABLE] == 'LOCALHOST'
