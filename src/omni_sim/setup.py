from glob import glob

from setuptools import find_packages, setup

package_name = 'omni_sim'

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
    description='Fisheye scene simulator of the paper room and the bag library generator.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'generate_bags = omni_sim.generate_bags:main',
            'camera_sim = omni_sim.camera_sim_node:main',
        ],
    },
)
