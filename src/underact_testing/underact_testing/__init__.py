"""underact_testing: what the tests and benchmarks share; no node imports it.

  domain.py    a ROS domain of this run's own, loopback only (the root conftest.py)
  waiting.py   wait_for: the one poll-until-true helper
  collector.py Collector: a node in the test process that keeps what the graph publishes
  graph.py     run_specs and the graph_processes fixture: graph.py's NodeSpecs as processes
  board.py     the emulator's trace, the driver's DRIVE log, EmulatorProcess, ClosedLoop
"""
