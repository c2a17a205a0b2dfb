from glob import glob

from setuptools import find_packages, setup

package_name = 'nonplanar_safety'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/hook', ['hook/executables_on_path.dsv']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/roads', glob('config/roads/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='nonplanar-safety maintainers',
    maintainer_email='maintainers@nonplanar-safety.dev',
    description='Predictive braking on nonplanar roads: surfaces, limits, SOCP planner, EBD and ROS 2 nodes.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'safety_node = nonplanar_safety.nodes.safety_node:main',
            'road_map_node = nonplanar_safety.nodes.road_map_node:main',
            'ebd_node = nonplanar_safety.nodes.ebd_node:main',
            'nonplanar-road = nonplanar_safety.cli.road_cli:main',
            'nonplanar-envelope = nonplanar_safety.cli.envelope_cli:main',
            'recorder_node = nonplanar_safety.recording.recorder:main',
            'nonplanar-record = nonplanar_safety.recording.recorder:main',
            'nonplanar-replay = nonplanar_safety.recording.replay:main',
        ],
    },
)
