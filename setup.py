"""Build script for antenna_es (ament_python).

Inside a ROS 2 install, colcon builds this package and rclpy and the message
packages come from the distribution, so ``install_requires`` deliberately names
no ROS wheel; it names ``sgp4`` only (the SGP4 propagator of program track;
package.xml has its system package, python3-sgp4).  Without a ROS install,
``.ci/setup`` installs the pinned requirements (``.ci/requirements.txt``, the
PyPI ROS wheels among them) first.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'antenna_es'

NODES = {
    'plant_simulator': 'antenna_es.nodes.plant_simulator:main',
    'signal_source': 'antenna_es.nodes.signal_source:main',
    'es_controller': 'antenna_es.nodes.es_controller:main',
    'baseline_controller': 'antenna_es.nodes.baseline_controller:main',
    'bag_recorder': 'antenna_es.nodes.bag_recorder:main',
    'bag_player': 'antenna_es.nodes.bag_player:main',
    'foxglove_server': 'antenna_es.nodes.foxglove_server:main',
    'scene_markers': 'antenna_es.nodes.scene_markers:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + PACKAGE + '/config/tle', glob('config/tle/*.tle')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/config/foxglove', glob('config/foxglove/*.json')),
    ],
    include_package_data=True,
    install_requires=['setuptools', 'sgp4'],
    # the cernml_es baseline only (GPL-3.0-or-later OR EUPL-1.2+, imported only when it is used)
    extras_require={'cernml': ['cernml-extremum-seeking==4.2.1']},
    zip_safe=False,
    maintainer='antenna_es developers',
    maintainer_email='dev@antenna-es.invalid',
    description='Extremum-seeking antenna pointing as a ROS 2 SIL node graph',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]
        + ['antenna-es = antenna_es.cli:main'],
    },
)
