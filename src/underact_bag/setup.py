from setuptools import find_packages, setup

package_name = 'underact_bag'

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
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='Record runs of the underact graph to MCAP (rosbag2 conventions), replay them, and analyse them',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = underact_bag.recorder:main',
            'player = underact_bag.player:main',
            'analyze = underact_bag.analysis:main',
            'bag_recover = underact_bag.recover:main'
        ],
    },
)
