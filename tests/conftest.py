"""Fixtures of the multi-process tests, from underact_testing."""
from underact_testing.graph import graph_processes  # noqa: F401  (a fixture: pytest finds it by name)
