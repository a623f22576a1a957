from glob import glob

from setuptools import find_packages, setup

package_name = 'omni_tracker'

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
    description='Circular Hough beacon detection and colour-histogram particle-filter beacon '
                'tracking.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'beacon_detector = omni_tracker.detector_node:main',
            'beacon_tracker = omni_tracker.tracker_node:main',
            'debug_view = omni_tracker.debug_view_node:main',
        ],
    },
)
