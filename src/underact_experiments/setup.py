from setuptools import find_packages, setup

package_name = 'underact_experiments'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='Studies of the switched controller: batch studies (region of attraction, robustness, gains) and in-process and board studies',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'study = underact_experiments.cli:main',
            'reproduce_thesis = underact_experiments.reproduce:main',
            'identify = underact_experiments.identify:main',
            'excitation = underact_experiments.excitation:main',
        ],
    },
)
