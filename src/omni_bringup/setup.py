from glob import glob

from setuptools import find_packages, setup

package_name = 'omni_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Omni-vision AGV team',
    maintainer_email='robotics@example.com',
    description='Graph-wide launch and parameters, MCAP bag replay and record tools for the '
                'omni-vision AGV graph.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'replay = omni_bringup.replay:main',
            'record = omni_bringup.record:main',
            'perception_graph = omni_bringup.perception_graph:main',
            'calibrate_mounting = omni_bringup.calibrate_mounting:main',
        ],
    },
)
