from glob import glob

from setuptools import find_packages, setup

package_name = 'crane_adaptive'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='crane_adaptive maintainers',
    maintainer_email='crane-adaptive@example.com',
    description='Adaptive disturbance-rejection control of a 2D crane (DREM with IV).',
    license='Apache-2.0',
    python_requires='>=3.10',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'crane-adaptive = crane_adaptive.cli:main',
        ],
    },
)
