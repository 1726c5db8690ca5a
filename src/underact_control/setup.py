from setuptools import find_packages, setup

package_name = 'underact_control'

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
    description='Collocated and non-collocated PFL controller nodes, the energy-switching supervisor, the reference node and the trajectory controller',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'collocated_controller = underact_control.controller_node:collocated_main',
            'noncollocated_controller = underact_control.controller_node:noncollocated_main',
            'supervisor = underact_control.supervisor_node:main',
            'reference = underact_control.reference_node:main',
            'trajectory_controller = underact_control.trajectory_node:main'
        ],
    },
)
