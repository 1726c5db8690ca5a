import glob
import os

from setuptools import find_packages, setup

package_name = 'underact_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'launch'), glob.glob('launch/*.launch.py')),
        # the workspace's config/ (parameter YAML), so an installed bringup finds it
        (os.path.join('share', package_name, 'config'), glob.glob('../../config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='Bringup: starts the underact node graph as separate processes, runs the demo',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bringup = underact_bringup.bringup:main',
            'demo = underact_bringup.demo:main',
        ],
    },
)
