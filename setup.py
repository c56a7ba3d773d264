"""ament_python / pip set-up for lfd_ros (one version number: read from package.xml)."""
import glob
import os
import re
import sys

from setuptools import Extension, find_packages, setup

PACKAGE = 'lfd_ros'
HERE = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(HERE, 'package.xml'), encoding='utf-8') as f:
    VERSION = re.search(r'<version>([^<]+)</version>', f.read()).group(1)

CSRC = 'lfd_ros/core/control/csrc'


def _ros_prefixes():
    """Install prefixes with rcl's C headers: a sourced ROS 2 (AMENT_PREFIX_PATH), the ros-rcl
    wheel of the build environment (pyproject.toml's build requirement), this interpreter's
    prefix (a venv the wheels were installed into)."""
    found = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    try:
        from importlib import metadata
        dist = metadata.distribution('ros-rcl')
        for f in dist.files or ():
            if str(f).replace(os.sep, '/').endswith('include/rcl/rcl/rcl.h'):
                found.append(os.path.abspath(os.path.join(str(dist.locate_file(f)),
                                                          *[os.pardir] * 4)))
    except Exception:  # noqa: BLE001 - no ros-rcl distribution: the other places
        pass
    found.append(sys.prefix)
    return [p for p in dict.fromkeys(found)
            if os.path.isfile(os.path.join(p, 'include', 'rcl', 'rcl', 'rcl.h'))]


def _rt_extensions():
    """lfd_controller's C tick thread on rcl (lfd_ros/ros/_rtcontroller.c); optional like
    _fastlaw: without rcl's headers or a compiler the node runs the Python tick."""
    prefixes = _ros_prefixes()
    if not prefixes:
        print('lfd_ros: rcl headers not found (ros-rcl wheel or a sourced ROS 2): the C tick '
              'thread is not built; lfd_controller runs the Python tick', file=sys.stderr)
        return []
    prefix = prefixes[0]
    include = sorted(glob.glob(os.path.join(prefix, 'include', '*', '')))
    return [Extension(
        'lfd_ros.ros._rtcontroller',
        ['lfd_ros/ros/_rtcontroller.c'] + [f'{CSRC}/{f}.c' for f in
                                           ('tick', 'law', 'reference', 'safety', 'mjmodel')],
        include_dirs=[CSRC] + include, library_dirs=[os.path.join(prefix, 'lib')],
        libraries=['rcl', 'rcutils', 'rmw'], extra_compile_args=['-O2', '-std=c11'],
        optional=True)]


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
    # The compiled 1 kHz control law (numpy reference in lfd_ros/core/control/law.py) and the
    # C tick thread; optional: without a C compiler the package installs and runs the
    # references, slower.
    ext_modules=[Extension('lfd_ros.core.control._fastlaw',
                           ['lfd_ros/core/control/_fastlaw.c', f'{CSRC}/law.c'],
                           include_dirs=['lfd_ros/core/control'],
                           extra_compile_args=['-O2', '-std=c99'], optional=True)]
    + _rt_extensions(),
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
