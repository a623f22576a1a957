from glob import glob

from setuptools import find_packages, setup

package_name = 'omni_calib'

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
    description='Fisheye lens calibration (lens centre, SVR mapping, radius-to-angle model, '
                'checkerboard) and the rectifier node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'calibrate = omni_calib.calibrate:main',
            'rectifier = omni_calib.rectifier_node:main',
            'camera = omni_calib.camera_node:main',
        ],
    },
)
