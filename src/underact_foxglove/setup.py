from setuptools import find_packages, setup

package_name = 'underact_foxglove'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/layouts', ['layouts/underact.json']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='foxglove_bridge node and Foxglove layout for the underact graph',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'foxglove_bridge = underact_foxglove.bridge:main',
            'make_layout = underact_foxglove.layout:main',
        ],
    },
)
