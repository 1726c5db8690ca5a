"""The thesis's test cases, once: the simulation cases of Table 4.2 (initial states, driven to
the origin) and the prototype cases of chapter V (desired states, from rest at 0)."""

# Simulation cases (Table 4.2): initial states [q1, dq1, q2, dq2], desired state the origin.
THESIS_CASES = {
    "x1": (2.0, 0.0, 0.0, 0.0),
    "x2": (0.0, 0.0, 2.0, 0.0),
    "x3": (2.0, 0.0, 2.0, 0.0),
}
# Prototype cases (chapter V): start at rest at 0, desired states.
PROTOTYPE_CASES = {
    "xd1": (2.0, 0.0, 0.0, 0.0),
    "xd2": (0.0, 0.0, 1.5, 0.0),
    "xd3": (1.0, 0.0, -1.0, 0.0),
    "xd4": (1.0, 0.0, 1.0, 0.0),
}
