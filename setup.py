from glob import glob
import os
from xml.etree import ElementTree

from setuptools import find_packages, setup

package_name = 'dpend_ros'
here = os.path.dirname(os.path.abspath(__file__))
# package.xml holds the one version; setup.py reads it so the two cannot disagree.
version = ElementTree.parse(os.path.join(here, 'package.xml')).getroot().findtext('version')

setup(
    name=package_name,
    version=version,
    packages=find_packages(exclude=['test']),
    # The identified designs, read by dpend_ros.core.model.plant without ament, and the
    # TVLQR swing-up's plans (dpend_ros.core.control.tvlqr) and the learned policies
    # (dpend_ros.core.control.policy).
    package_data={'dpend_ros.core.model': ['designs/*.yml'],
                  'dpend_ros.core.control': ['plans/*.csv', 'policies/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.xacro')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
        ('share/' + package_name + '/web', glob('dpend_ros/web/static/*')),
        ('share/' + package_name + '/foxglove', glob('foxglove/*.json')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'threadpoolctl', 'aiohttp', 'mcap'],
    extras_require={
        'plot': ['matplotlib'],
        'chaos': ['matplotlib', 'tqdm', 'dask[distributed]'],
        'fast': ['numba'],
        'gym': ['gymnasium'],
        'test': ['pytest', 'scipy', 'hypothesis', 'pin', 'mcap-ros2-support', 'rosbags'],
    },
    zip_safe=True,
    maintainer='dpend_ros maintainers',
    maintainer_email='maintainers@dpend-ros.example.com',
    description='Double-pendulum simulation for ROS 2 with a phase-space recorder and plots.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim = dpend_ros.ros.nodes.sim_node:main',
            'recorder = dpend_ros.ros.nodes.recorder_node:main',
            'plot = dpend_ros.tools.plot:main',
            'swingup = dpend_ros.ros.nodes.swingup_node:main',
            'mppi = dpend_ros.ros.nodes.mppi_node:main',
            'policy = dpend_ros.ros.nodes.policy_node:main',
            'view = dpend_ros.ros.nodes.view_node:main',
            'chaos = dpend_ros.tools.chaos:main',
            'benchmark = dpend_ros.ros.harness.benchmark:main',
            'replay = dpend_ros.ros.nodes.replay_node:main',
            'recover = dpend_ros.ros.bag:main_recover',
        ],
        # Read by Gymnasium releases that load env plugins (before 1.0); 1.x registers
        # the ids when dpend_ros.envs (or dpend_ros, after gymnasium) is imported.
        'gymnasium.envs': ['dpend_ros = dpend_ros.envs:register_envs'],
    },
)
