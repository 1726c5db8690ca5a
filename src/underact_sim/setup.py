from setuptools import find_packages, setup

package_name = 'underact_sim'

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
    description='Plant simulator node for the two-link underactuated arm',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_simulator = underact_sim.plant_simulator:main'
        ],
    },
)
