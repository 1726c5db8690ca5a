"""The URDF: Table 4.1's links and joints, joint names of joint_states, and the shipped file
equal to what the generator makes from the model."""
import os
import xml.etree.ElementTree as ET

import pytest

from underact_core.interfaces import JOINT_NAMES
from underact_core.model import PROTOTYPE_ARM, SIMULATION_ARM
from underact_description.urdf import arm_urdf

pytestmark = pytest.mark.unit

SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "urdf", "underact_arm.urdf")


def test_the_shipped_urdf_is_the_generated_one_for_table_4_1():
    with open(SHIPPED) as f:
        assert f.read() == arm_urdf(SIMULATION_ARM)


@pytest.mark.parametrize("arm", [SIMULATION_ARM, PROTOTYPE_ARM])
def test_links_and_joints_carry_the_tables_values(arm):
    robot = ET.fromstring(arm_urdf(arm))
    joints = {j.get("name"): j for j in robot.findall("joint")}
    assert tuple(joints) == JOINT_NAMES
    shoulder, elbow = joints["shoulder"], joints["elbow"]
    assert (shoulder.find("parent").get("link"), shoulder.find("child").get("link")) == ("base_link", "link1")
    assert (elbow.find("parent").get("link"), elbow.find("child").get("link")) == ("link1", "link2")
    assert all(j.get("type") == "continuous" and j.find("axis").get("xyz") == "0 0 1" for j in joints.values())
    assert float(elbow.find("origin").get("xyz").split()[0]) == arm.l1
    assert float(elbow.find("limit").get("effort")) == 0.0                      # passive
    assert float(elbow.find("dynamics").get("damping")) == arm.fv2
    assert float(elbow.find("dynamics").get("friction")) == arm.fs2
    links = {link.get("name"): link for link in robot.findall("link")}
    for name, mass, com, izz, length in (("link1", arm.m1, arm.r1, arm.I1, arm.l1), ("link2", arm.m2, arm.r2, arm.I2, arm.l2)):
        inertial = links[name].find("inertial")
        assert float(inertial.find("mass").get("value")) == mass
        assert float(inertial.find("origin").get("xyz").split()[0]) == com
        assert float(inertial.find("inertia").get("izz")) == izz
        assert float(links[name].find("visual/geometry/box").get("size").split()[0]) == length
