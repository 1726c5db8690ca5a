"""One-way layers: every package's imports (and the packages it starts by name) against the
table of docs/architecture.md and its package.xml.

The imports are parsed with ast, lazy ones inside functions included; a package's runtime
code (its module and launch/) must declare each in exec_depend (or depend), its test/ code
in exec_depend, test_depend or depend.  An edge between our packages must be in the table
and go to a lower layer."""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[3]
SRC = ROOT / "src"
ARCHITECTURE = ROOT / "docs" / "architecture.md"

# A third-party module -> its package.xml key (rosdep's name); ROS packages are their own key.
MODULE_KEYS = {
    "yaml": "python3-yaml", "numpy": "python3-numpy", "matplotlib": "python3-matplotlib",
    "serial": "python3-serial", "mcap": "python3-mcap", "mcap_ros2": "python3-mcap-ros2-support",
    "foxglove": "python3-foxglove-sdk", "pytest": "python3-pytest", "hypothesis": "python3-hypothesis",
    "sympy": "python3-sympy", "mujoco": "python3-mujoco", "rosbags": "python3-rosbags",
    "dask": "python3-dask-distributed", "tqdm": "python3-tqdm", "numba": "python3-numba", "scipy": "python3-scipy",
    "casadi": "python3-casadi",
}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "ament_index_python", "launch", "launch_ros", "rosidl_runtime_py"}
STARTERS = {"NodeSpec", "executable_path"}       # first argument: the package started


def read_table(text: str) -> dict:
    """{package: (layer, {allowed packages})} from the doc's table."""
    table = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*`(underact_\w+)`\s*\|\s*(\d+)[^|]*\|([^|]*)\|\s*$", line)
        if m:
            table[m.group(1)] = (int(m.group(2)), set(re.findall(r"`(underact_\w+)`", m.group(3))))
    return table


def declared(package_xml: Path) -> tuple:
    """(runtime keys, test keys) of a package.xml."""
    root = ET.parse(package_xml).getroot()
    keys = {tag: {e.text.strip() for e in root.findall(tag)} for tag in ("depend", "exec_depend", "test_depend")}
    runtime = keys["depend"] | keys["exec_depend"]
    return runtime, runtime | keys["test_depend"]


def key_of(module: str) -> str | None:
    """The package.xml key of a top-level module; None for the standard library."""
    if module in sys.stdlib_module_names or module == "__future__":
        return None
    if module.startswith("underact_") or module in ROS_PACKAGES or module.endswith("_msgs"):
        return module
    return MODULE_KEYS.get(module, f"<unknown module {module}: add it to MODULE_KEYS>")


def uses(path: Path) -> set:
    """(key, line, what) of every import and every start-by-name in one Python file."""
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        modules = []
        if isinstance(node, ast.Import):
            modules = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module]
        for m in modules:
            key = key_of(m.split(".")[0])
            if key:
                out.add((key, node.lineno, f"import {m}"))
        if isinstance(node, ast.Call):
            name = getattr(node.func, "id", getattr(node.func, "attr", None))
            started = None
            if name in STARTERS and node.args and isinstance(node.args[0], ast.Constant):
                started = node.args[0].value
            for kw in node.keywords if name == "Node" else ():
                if kw.arg == "package" and isinstance(kw.value, ast.Constant):
                    started = kw.value.value
            if isinstance(started, str) and started.startswith("underact_"):
                out.add((started, node.lineno, f"starts {started}"))
    return out


def files_of(package_dir: Path) -> tuple:
    """(runtime files, test files) of a package."""
    runtime = [p for p in package_dir.rglob("*.py") if "test" not in p.relative_to(package_dir).parts[:1]
               and p.name != "setup.py"]
    tests = list((package_dir / "test").rglob("*.py")) if (package_dir / "test").is_dir() else []
    return runtime, tests


def violations(src: Path, table: dict) -> list:
    found = []
    for package_dir in sorted(p for p in src.iterdir() if (p / "package.xml").is_file()):
        package = package_dir.name
        if package not in table:
            found.append(f"{package}: not in the layer table of docs/architecture.md")
            continue
        layer, allowed = table[package]
        runtime_keys, test_keys = declared(package_dir / "package.xml")
        runtime, tests = files_of(package_dir)
        for files, keys, kind in ((runtime, runtime_keys, "exec_depend"), (tests, test_keys, "test_depend")):
            for path in files:
                for key, line, what in sorted(uses(path)):
                    where = f"{path.relative_to(src)}:{line}: {what}"
                    if key.startswith("<unknown"):
                        found.append(f"{where}: {key}")
                        continue
                    if key == package:
                        continue
                    if key.startswith("underact_"):
                        if key not in table:
                            found.append(f"{where}: {key} is not in the layer table")
                        elif key not in allowed:
                            found.append(f"{where}: {package} may not use {key} (not in its row)")
                        elif table[key][0] >= layer:
                            found.append(f"{where}: {key} (layer {table[key][0]}) is not below {package} "
                                         f"(layer {layer})")
                    if key not in keys:
                        found.append(f"{where}: {key} is not declared in {package}/package.xml ({kind})")
    return found


def test_the_table_of_the_doc_lists_every_package_and_points_only_down():
    table = read_table(ARCHITECTURE.read_text())
    packages = {p.name for p in SRC.iterdir() if (p / "package.xml").is_file()}
    assert set(table) == packages
    for package, (layer, allowed) in table.items():
        for target in allowed:
            assert target in table and table[target][0] < layer, (package, target)


def test_every_import_and_start_is_allowed_by_the_table_and_declared_in_package_xml():
    problems = violations(SRC, read_table(ARCHITECTURE.read_text()))
    assert not problems, "\n".join(problems)


def test_underact_core_imports_no_ros():
    runtime, _ = files_of(SRC / "underact_core")
    ros = sorted((str(p.relative_to(SRC)), what) for p in runtime for key, _, what in uses(p)
                 if key in ROS_PACKAGES or key.endswith("_msgs") or (key.startswith("underact_") and key != "underact_core"))
    assert ros == []


def _package(src: Path, name: str, code: str, depends=(), test_code: str | None = None):
    d = src / name
    (d / name).mkdir(parents=True)
    (d / name / "mod.py").write_text(code)
    if test_code is not None:
        (d / "test").mkdir()
        (d / "test" / "test_x.py").write_text(test_code)
    deps = "".join(f"<exec_depend>{k}</exec_depend>" for k in depends)
    (d / "package.xml").write_text(f"<package format='3'><name>{name}</name>{deps}</package>")


TOY = {"underact_core": (0, set()), "underact_ros": (1, {"underact_core"}),
       "underact_bag": (2, {"underact_core", "underact_ros"}), "underact_bringup": (4, {"underact_bag"})}


@pytest.mark.parametrize("case, expected, culprit", [
    ("upward", "underact_core may not use underact_bag", "underact_core/"),
    ("undeclared", "yaml is not declared", "underact_bag/"),
    ("undeclared_ours", "underact_core is not declared in underact_ros/package.xml", "underact_ros/"),
    ("start", "underact_bag may not use underact_bringup", "underact_bag/"),
    ("unknown", "unknown module somethingelse", "underact_bag/"),
])
def test_the_checker_catches_each_kind_of_violation(tmp_path, case, expected, culprit):
    _package(tmp_path, "underact_core", "import math\n" + ("def f():\n    import underact_bag\n" if case == "upward" else ""))
    _package(tmp_path, "underact_ros", "import underact_core\n" if case == "undeclared_ours" else "x = 1\n",
             depends=() if case == "undeclared_ours" else ("underact_core",))
    bag = {"undeclared": "import yaml\n", "start": "NodeSpec('underact_bringup', 'bringup')\n",
           "unknown": "import somethingelse\n"}.get(case, "import rclpy\n")
    _package(tmp_path, "underact_bag", bag, depends=("rclpy", "underact_bringup"))
    _package(tmp_path, "underact_bringup", "from underact_bag import mod\n", depends=("underact_bag",))
    problems = violations(tmp_path, TOY)
    assert any(expected in p for p in problems), problems
    assert all(p.startswith(culprit) for p in problems), problems     # and nothing about the clean packages


def test_the_checker_passes_a_clean_tree(tmp_path):
    _package(tmp_path, "underact_core", "import math\n")
    _package(tmp_path, "underact_ros", "import rclpy\nfrom underact_core import model\n",
             depends=("rclpy", "underact_core"), test_code="import pytest\nimport underact_ros\n")
    assert violations(tmp_path, {"underact_core": (0, set()), "underact_ros": (1, {"underact_core"})}) == [
        "underact_ros/test/test_x.py:1: import pytest: python3-pytest is not declared in underact_ros/package.xml (test_depend)"]


def test_the_root_conftest_needs_neither_ros_nor_the_bringup():
    """The model's unit tests run with underact_core alone: conftest.py and what it imports
    (underact_testing.domain) use the standard library, and pytest itself, and nothing else."""
    conftest = uses(ROOT / "conftest.py")
    assert {key for key, _, _ in conftest} == {"underact_testing", "python3-pytest"}
    domain = uses(SRC / "underact_testing" / "underact_testing" / "domain.py")
    assert domain == set()
