"""Install vibration_shaping_ros (ament_python; colcon runs this file)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'vibration_shaping_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='vibration_shaping_ros maintainers',
    maintainer_email='maintainers@vibration-shaping-ros.example.org',
    description='Vibration-free point-to-point motion (shaped trajectories) for flexible joints',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'trajectory_generator = vibration_shaping_ros.nodes.trajectory_generator:main',
            'flexible_axis_sim = vibration_shaping_ros.nodes.flexible_axis_sim:main',
            'vibration-shaping = vibration_shaping_ros.cli:main',
        ],
    },
)
