#!/usr/bin/env python3
"""Write the ament_python boilerplate (package.xml, setup.py, setup.cfg, resource marker)
for one package from a short description, so every package follows the same layout.

usage: write_package_files.py PACKAGE "description" "dep1 dep2" "exe=module:func ..." [data_dirs]
"""
import os
import sys

pkg, description, deps, exes = sys.argv[1:5]
data_dirs = sys.argv[5].split() if len(sys.argv) > 5 else []
root = os.path.join("src", pkg)
os.makedirs(os.path.join(root, "resource"), exist_ok=True)
open(os.path.join(root, "resource", pkg), "w").close()
dep_lines = "\n".join(f"  <exec_depend>{d}</exec_depend>" for d in deps.split())
with open(os.path.join(root, "package.xml"), "w") as f:
    f.write(f"""<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>{pkg}</name>
  <version>0.1.0</version>
  <description>{description}</description>
  <maintainer email="maintainers@underact.invalid">underact maintainers</maintainer>
  <license>Apache-2.0</license>

{dep_lines}
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
""")
entry = ",\n".join(f"            '{e.split('=')[0]} = {e.split('=')[1]}'" for e in exes.split())
data = "".join(
    f"\n        (os.path.join('share', package_name, '{d}'), glob.glob('{d}/*')),"
    for d in data_dirs)
with open(os.path.join(root, "setup.py"), "w") as f:
    f.write(f"""import glob
import os

from setuptools import find_packages, setup

package_name = '{pkg}'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),{data}
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='underact maintainers',
    maintainer_email='maintainers@underact.invalid',
    description='{description}',
    license='Apache-2.0',
    entry_points={{
        'console_scripts': [
{entry}
        ],
    }},
)
""")
with open(os.path.join(root, "setup.cfg"), "w") as f:
    f.write(f"""[develop]
script_dir=$base/lib/{pkg}
[install]
install_scripts=$base/lib/{pkg}
""")
