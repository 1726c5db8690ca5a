"""The colcon install layout `ros2 run` relies on: each package in the ament index, each
executable under <prefix>/lib/<package>/, startable from there."""
import os
import subprocess

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory, get_packages_with_prefixes

from underact_bringup.processes import LaunchError, executable_path, graph_environment

pytestmark = pytest.mark.graph

EXECUTABLES = {
    "underact_sim": ["plant_simulator"],
    "underact_control": ["collocated_controller", "noncollocated_controller", "supervisor", "reference"],
    "underact_bringup": ["bringup", "demo"],
    "underact_experiments": ["reproduce_thesis", "study"],
    "underact_realtime": ["control_loop"],
}


@pytest.mark.parametrize("package", sorted(EXECUTABLES) + ["underact_core", "underact_cli", "underact_description", "underact_foxglove",
                                                         "underact_ros", "underact_testing"])
def test_package_is_in_the_ament_index(package):
    prefix = get_package_prefix(package)
    assert package in get_packages_with_prefixes()
    marker = os.path.join(prefix, "share", "ament_index", "resource_index", "packages", package)
    assert os.path.exists(marker)
    assert os.path.isfile(os.path.join(get_package_share_directory(package), "package.xml"))


@pytest.mark.parametrize("package,executable", [(p, e) for p, exes in EXECUTABLES.items() for e in exes])
def test_executable_is_where_ros2_run_looks_and_starts(package, executable):
    path = executable_path(package, executable)
    assert path == os.path.join(get_package_prefix(package), "lib", package, executable)
    if executable in ("bringup", "demo", "reproduce_thesis", "study"):
        result = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=30, env=graph_environment())
        assert result.returncode == 0 and "usage" in result.stdout
    else:
        # a node started from its installed path, with a bad parameter: it must get far
        # enough to parse its parameters (so the entry point and imports work), then stop
        result = subprocess.run([path, "--ros-args", "-p", "arm.m1:=-1.0", "-p", "kp:=-1.0", "-p", "min_dwell:=-1.0",
                                 "-p", "desired_state:=[1.0]"],
                                capture_output=True, text=True, timeout=30, env=graph_environment())
        assert result.returncode == 2 and result.stderr.startswith("error: "), result.stderr


def test_unknown_executable_is_a_clear_error():
    with pytest.raises(LaunchError, match="has no executable 'warp_drive'"):
        executable_path("underact_sim", "warp_drive")
    with pytest.raises(LaunchError, match="not in the ament index"):
        executable_path("no_such_package", "x")


def test_workspace_config_is_installed_with_the_bringup():
    share = get_package_share_directory("underact_bringup")
    for name in ("graph.yaml", "arm_simulation.yaml", "arm_prototype.yaml"):
        assert os.path.isfile(os.path.join(share, "config", name))


@pytest.mark.parametrize("package,executable", [("underact_cli", "underact"), ("underact_description", "make_urdf"),
                                                ("underact_foxglove", "make_layout")])
def test_tools_of_the_new_packages_are_where_ros2_run_looks(package, executable):
    path = executable_path(package, executable)
    assert path == os.path.join(get_package_prefix(package), "lib", package, executable)
    result = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=30, env=graph_environment())
    assert result.returncode == 0 and "usage" in result.stdout


def test_the_urdf_and_the_layout_are_installed():
    from underact_description.urdf import arm_urdf, installed_urdf_path
    from underact_foxglove.layout import installed_layout_path, layout_json
    assert open(installed_urdf_path()).read() == arm_urdf()
    assert open(installed_layout_path()).read() == layout_json()
    assert get_package_prefix("underact_foxglove") in get_packages_with_prefixes().values()
