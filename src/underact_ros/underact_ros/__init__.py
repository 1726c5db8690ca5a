"""underact_ros: the thin ROS 2 layer between underact_core (pure Python) and the nodes.

  parameters.py  Param, one declarative row per parameter (name, type, default, bounds,
                 description); declare_parameters declares a node's table with a
                 ParameterDescriptor each and refuses out-of-bounds sets in one line
  spin.py        ros_session and spin_node: the one way every node starts, spins and stops
  messages.py    JointState <-> (stamp, state)
  cdr.py         the graph's messages as serialized bytes, written and read with struct
  qos.py         the reliable, deep QoS profile every graph topic uses
  sample_publisher.py  per-sample publishing of serialized bytes, only while a reader is matched
  cpu_affinity.py      the control loop's thread on a CPU of its own, the rest of ours off it
"""
