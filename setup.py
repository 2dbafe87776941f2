from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'crane_adaptive'

# The hot path of the simulator, compiled with mypyc when CRANE_ADAPTIVE_MYPYC=1 (the same
# sources, which stay importable as pure Python). The other core modules stay interpreted.
MYPYC_MODULES = ['units', 'transforms', 'model', 'filters', 'reference', 'estimator', 'control',
                 'baselines', 'industrial', 'samples', 'loop', 'simulator']


def mypyc_extensions():
    """
    Return the compiled extensions if CRANE_ADAPTIVE_MYPYC is 1/true/yes/on, else none.

    Opt-in only: a plain ``colcon build`` or ``pip install`` (with or without mypy on the
    machine) gives the pure-Python package. The type checking of the compiled modules uses
    the [mypy] sections of setup.cfg; a type error fails the build.
    """
    requested = os.environ.get('CRANE_ADAPTIVE_MYPYC', '').strip().lower()
    if requested not in ('1', 'true', 'yes', 'on'):
        return []
    try:
        from mypyc.build import mypycify
    except ImportError as error:
        raise SystemExit('CRANE_ADAPTIVE_MYPYC=1 needs mypy (with mypyc) in the build '
                         f'environment: {error}') from error
    return mypycify([f'{package_name}/core/{name}.py' for name in MYPYC_MODULES],
                    opt_level='3', group_name=f'{package_name}_core')


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={'crane_adaptive.nodes': ['fastdds_profiles.xml']},
    ext_modules=mypyc_extensions(),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
        ('share/' + package_name + '/foxglove', glob('foxglove/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='crane_adaptive maintainers',
    maintainer_email='crane-adaptive@example.com',
    description='Adaptive disturbance-rejection control of a 2D crane (DREM with IV).',
    license='Apache-2.0',
    python_requires='>=3.10',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'crane-adaptive = crane_adaptive.cli:main',
            'plant = crane_adaptive.nodes.entry:plant',
            'controller = crane_adaptive.nodes.entry:controller',
            'reference = crane_adaptive.nodes.entry:reference',
            'recorder = crane_adaptive.nodes.entry:recorder',
            'bringup = crane_adaptive.nodes.entry:bringup',
            'visualizer = crane_adaptive.nodes.entry:visualizer',
        ],
    },
)
