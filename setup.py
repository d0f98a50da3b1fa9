"""Install the kitchen_sim ROS 2 package (ament_python): the world, the agents, the nodes."""

import glob
import os

from setuptools import setup

PACKAGE = 'kitchen_sim'


def config_files():
    """(install dir, files) pairs for everything under config/, keeping sub-folders."""
    pairs = {}
    for path in glob.glob('config/**/*.yaml', recursive=True):
        target = os.path.join('share', PACKAGE, os.path.dirname(path))
        pairs.setdefault(target, []).append(path)
    return sorted(pairs.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=['kitchen_sim', 'kitchen_sim.ros', 'hrl_agent', 'hrl_agent.learn',
              'hrl_agent.ros', 'hrl_agent.lab'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob.glob('launch/*.py')),
    ] + config_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Kitchen HRL maintainers',
    maintainer_email='maintainers@kitchen-sim.org',
    description='Lifelong hierarchical RL for a household robot, as a ROS 2 node suite.',
    license='Apache-2.0',
    # ray: the Ray backend of hrl_experiments (requirements-ray.txt pins its dependencies too)
    extras_require={'test': ['pytest'], 'ray': ['ray==2.53.0']},
    entry_points={
        'console_scripts': [
            'sim_node = kitchen_sim.ros.sim_node:main',
            'master_node = hrl_agent.ros.master_node:main',
            'subpolicy_node = hrl_agent.ros.subpolicy_node:main',
            'trainer_node = hrl_agent.ros.trainer_node:main',
            'rollout = hrl_agent.ros.rollout_graph:main',
            'kitchen_fault_load = hrl_agent.ros.fault_load:main',
            'kitchen_difficulty = kitchen_sim.difficulty:main',
            'kitchen_bench = kitchen_sim.bench:main',
            'hrl_train = hrl_agent.lab.train:main',
            'hrl_bench = hrl_agent.lab.bench:main',
            'hrl_experiments = hrl_agent.lab.experiments:main',
            'hrl_competence = hrl_agent.lab.competence:main',
            'hrl_lifelong = hrl_agent.lab.lifelong:main',
            'hrl_specialisation = hrl_agent.lab.specialisation:main',
            'hrl_transfer = hrl_agent.lab.transfer:main',
            'hrl_episode_gif = hrl_agent.lab.episode_gif:main',
            'hrl_detours = hrl_agent.lab.detours:main',
            'hrl_job_versions = hrl_agent.lab.job_versions:main',
            'hrl_known_goals = hrl_agent.lab.known_goals:main',
            'hrl_exploration_probe = hrl_agent.lab.exploration_probe:main',
        ],
    },
)
