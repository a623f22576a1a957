from glob import glob

from setuptools import find_packages, setup

package_name = 'agv_base_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Omni-vision AGV team',
    maintainer_email='robotics@example.com',
    description='Serial bridge to the AGV motor/servo controller with a CRC-checked protocol and '
                'a firmware simulator.',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'hypothesis']},
    entry_points={
        'console_scripts': [
            'base_driver = agv_base_driver.base_driver_node:main',
            'firmware_sim = agv_base_driver.firmware_sim_node:main',
        ],
    },
)
