from setuptools import find_packages, setup

package_name = 'nonplanar_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/fastdds_localhost.xml', 'config/fastdds_network.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='nonplanar-safety maintainers',
    maintainer_email='maintainers@nonplanar-safety.dev',
    description='Topic contract of nonplanar-safety: names, types, QoS, frames, units and validating codecs.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
