from glob import glob

from setuptools import find_packages, setup

package_name = 'nonplanar_sim_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/hook', ['hook/executables_on_path.dsv']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='nonplanar-safety maintainers',
    maintainer_email='maintainers@nonplanar-safety.dev',
    description='Vehicle simulator on nonplanar road surfaces and its ROS 2 nodes.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim_node = nonplanar_sim_bridge.nodes.sim_node:main',
            'driver_node = nonplanar_sim_bridge.nodes.driver_node:main',
        ],
    },
)
