from glob import glob

from setuptools import find_packages, setup

package_name = 'nonplanar_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/hook', ['hook/executables_on_path.dsv']),
        ('share/' + package_name + '/config', glob('config/*.json')),
        # the demo's real-map cases: the map with its licence notice and source (config/maps/README.md)
        ('share/' + package_name + '/config/maps', glob('config/maps/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='nonplanar-safety maintainers',
    maintainer_email='maintainers@nonplanar-safety.dev',
    description='The wiring of nonplanar-safety: graph description, launchers, launch files, demo, Foxglove bridge.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'nonplanar-launch = nonplanar_bringup.launcher:main',
            'graph_container = nonplanar_bringup.launcher:container_main',
            'nonplanar-demo = nonplanar_bringup.demo:main',
            'foxglove_node = nonplanar_bringup.nodes.foxglove_node:main',
        ],
    },
)
