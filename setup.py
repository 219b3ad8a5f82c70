"""ament_python package for semantic visual teach and repeat."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'semantic_vtr'

NODES = {
    'bag_player': 'semantic_vtr.nodes.bag_player:main',
    'bag_recorder': 'semantic_vtr.nodes.bag_recorder:main',
    'turtlebot_sim': 'semantic_vtr.nodes.turtlebot_sim:main',
    'detector': 'semantic_vtr.nodes.detector:main',
    'relocalizer': 'semantic_vtr.nodes.relocalizer:main',
    'slam_frontend': 'semantic_vtr.nodes.slam_frontend:main',
    'semantic_mapper': 'semantic_vtr.nodes.semantic_mapper:main',
    'path_follower': 'semantic_vtr.nodes.path_follower:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.txt') +
         glob('config/*.xml') + glob('config/*.rviz') + glob('config/*.json')),
        (f'share/{PACKAGE}/launch', glob('launch/*.py')),
        (f'share/{PACKAGE}/models', glob('models/*.onnx')),  # (none shipped: put one there)
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='semantic_vtr maintainers',
    maintainer_email='maintainers@semantic-vtr.invalid',
    description='Monocular semantic visual teach and repeat (ROS 2 Jazzy).',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]
        + ['semantic-vtr = semantic_vtr.cli.main:main'],
    },
)
