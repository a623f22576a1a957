from setuptools import find_packages, setup

package_name = 'omni_lab'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Omni-vision AGV team',
    maintainer_email='robotics@example.com',
    description='The lab above the product: bag evaluation, demo, tracker comparison, closed '
                'loop.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'bag_eval = omni_lab.bag_eval:main',
            'demo = omni_lab.demo:main',
            'compare_trackers = omni_lab.compare_trackers:main',
            'evaluate_tracking = omni_lab.tracking_evaluation:main',
            'closed_loop = omni_lab.closed_loop:main',
            'parameter_docs = omni_lab.parameter_docs:main',
            'image_stream = omni_lab.image_stream:main',
            'throughput_bench = omni_lab.throughput:main',
            'bench_calibration = omni_lab.calibration_bench:main',
        ],
    },
)
