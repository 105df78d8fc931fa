"""Build script of the sma_control ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sma_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
        ('share/' + PACKAGE + '/layouts', glob('layouts/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='sma_control maintainers',
    maintainer_email='maintainers@sma-control.dev',
    description='Gain-scheduled PI force control of shape-memory-alloy wires.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller = sma_control.nodes.controller_node:main',
            'reference = sma_control.nodes.reference_node:main',
            'excite = sma_control.nodes.excite_node:main',
            'identify = sma_control.nodes.identify_cli:main',
            'reindex = sma_control.nodes.reindex_cli:main',
            'record = sma_control.nodes.record_node:main',
            'demo = sma_loop.demo:main',
            'tune = sma_loop.tune_cli:main',
            'sim_plant = sma_hw.nodes.sim_plant_node:main',
            'hardware = sma_hw.nodes.hardware_node:main',
            'view = sma_control.nodes.view_node:main',
            'play = sma_control.nodes.play_node:main',
        ],
    },
)
