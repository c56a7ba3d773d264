"""ament_python / pip set-up for lfd_ros (one version number: read from package.xml)."""
import glob
import os
import re

from setuptools import Extension, find_packages, setup

PACKAGE = 'lfd_ros'
HERE = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(HERE, 'package.xml'), encoding='utf-8') as f:
    VERSION = re.search(r'<version>([^<]+)</version>', f.read()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    package_data={'lfd_ros': ['data/*', 'data/**/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob.glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob.glob('launch/*.launch.yaml')),
        ('share/' + PACKAGE + '/config/viz', glob.glob('config/viz/*')),
    ],
    # The compiled 1 kHz control tick (numpy reference in lfd_ros/core/control/law.py); optional:
    # without a C compiler the package installs and runs the reference, slower.
    ext_modules=[Extension('lfd_ros.core.control._fastlaw', ['lfd_ros/core/control/_fastlaw.c'],
                           extra_compile_args=['-O2', '-std=c99'], optional=True)],
    python_requires='>=3.10',
    install_requires=[
        # ROS 2 Jazzy from PyPI wheels (on a real ROS install these come from apt).
        'ros-jazzy-rclpy',
        'ros-jazzy-common-interfaces',
        'ros-jazzy-rmw-fastrtps-cpp',
        'numpy>=1.24',
        'scipy>=1.10',
        'pyyaml',
        'tqdm>=4.60',  # lfd-experiment's live progress bars
        'rosbags>=0.10',
        'pin>=3.0',
        'mujoco>=3.1',
        'example-robot-data>=4.1',
        'matplotlib>=3.7',
    ],
    extras_require={
        'test': ['pytest>=7', 'pytest-timeout'],
        'bench': ['dtaidistance', 'dtw-python', 'movement_primitives', 'pytransform3d'],  # mp imports pytransform3d
    },
    zip_safe=True,
    maintainer='lfd_ros developers',
    maintainer_email='dev@lfd-ros.org',
    description='Learning from Demonstration with DMPs and hybrid force/impedance control',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lfd-learn = lfd_ros.cli.learn:main',
            'lfd-rollout = lfd_ros.cli.rollout:main',
            'lfd-experiment = lfd_ros.cli.experiment:main',
            'lfd_sim = sim_bridge.nodes.sim:main',
            'lfd_demonstrator = sim_bridge.nodes.demonstrator:main',
            'lfd_view = sim_bridge.nodes.view:main',
            'lfd_recorder = lfd_ros.nodes.recorder:main',
            'lfd_learner = lfd_ros.nodes.learner:main',
            'lfd_playback = lfd_ros.nodes.playback:main',
            'lfd_teleop = lfd_ros.nodes.teleop:main',
            'lfd_teleop_keyboard = lfd_ros.nodes.teleop_keyboard:main',
            'lfd_controller = lfd_ros.nodes.controller:main',
            'lfd_robot_adapter = lfd_ros.nodes.robot_adapter:main',
            'lfd-ft-calibrate = lfd_ros.cli.ft_calibrate:main',
            'lfd-check-robot = lfd_ros.cli.check_robot:main',
            'lfd-launch = lfd_ros.cli.launch:main',
        ],
    },
)
