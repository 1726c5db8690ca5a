from setuptools import find_packages, setup

package_name = 'underact_board_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'PROTOCOL.md', 'README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='Serial driver and board emulator for the underactuated arm prototype: framed binary protocol to the dsPIC board, joint states from encoder counts, torque commands to PWM duty',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'board_driver = underact_board_driver.driver_node:main',
            'board_emulator = underact_board_driver.emulator.cli:main'
        ],
    },
)
