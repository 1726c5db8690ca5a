from setuptools import find_packages, setup

package_name = 'underact_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', ['urdf/underact_arm.urdf']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='URDF of the two-link underactuated arm (thesis Table 4.1)',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'make_urdf = underact_description.urdf:main',
        ],
    },
)
