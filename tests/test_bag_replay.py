"""Replay reproduces a run: the joint_states of a recorded lockstep run, played into fresh
controller1/controller2 processes (the supervisor hears the state through their commands), make
them and a fresh supervisor send the recorded torque commands
again, one for one.  The player is paced by torque_command (each state waits for its answer):
a lockstep run steps in about a millisecond, faster than three fresh Python processes on
a loaded CI machine answer, and the supervisor drops stamps that a newer answer overtook."""
import time

import pytest

from underact_bag.reader import bag_info, iter_decoded
from underact_bringup.bringup import run_graph
from underact_bringup.graph import RunConfig, sim_graph
from underact_core.cases import THESIS_CASES
from underact_bringup.processes import NodeSpec, ProcessGroup
from underact_testing.collector import Collector
from underact_testing.waiting import wait_for

pytestmark = pytest.mark.graph

OUTPUTS = ["torque_command", "supervisor/active_controller", "controller1/command", "controller2/command"]


def values(bag, topic):
    return [m.data for _, _, _, m in iter_decoded(str(bag), [topic])]


def commands(bag, which):
    return [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.effort[0])
            for _, _, _, m in iter_decoded(str(bag), [f"/controller{which}/command"])]


def test_replaying_joint_states_into_fresh_nodes_reproduces_the_recorded_commands(tmp_path):
    original = tmp_path / "original.mcap"
    run = RunConfig(scenario="x3", initial_state=THESIS_CASES["x3"], duration=3.0, record=str(original))
    code, group = run_graph(sim_graph(run), output=None, timeout=120)
    assert code == 0, "\n".join(f"[{k}] {l}" for k, v in group.lines.items() for l in v[-10:])
    info = bag_info(str(original))
    assert info.complete and info.topics["/joint_states"]["count"] == 301

    replayed = tmp_path / "replayed.mcap"
    nodes = [s for s in sim_graph(RunConfig(scenario="x3", duration=3.0))
             if s.label in ("controller1", "controller2", "supervisor")]
    recorder = NodeSpec("underact_bag", "recorder", "replay_recorder",
                        params={"output": str(replayed), "topics": OUTPUTS})
    player = NodeSpec("underact_bag", "player", "player", required=True,
                      args=[str(original), "--topics", "/joint_states", "--wait-subscribers", "2",
                            "--pace-by", "/torque_command", "--delay", "2.0", "--no-clock"])
    group = ProcessGroup(output=None)
    probe = Collector({}, name="replay_probe")
    try:
        group.start(recorder)
        for spec in nodes:
            group.start(spec)
        # the recorder subscribes to a topic once discovery shows it: the player starts only
        # when it has subscribed to all four (a loaded machine once let it miss the first
        # 268 commands), and then waits 2 s more for the writers to match it
        assert wait_for(lambda: all(probe.reads("replay_recorder", "/" + t) for t in OUTPUTS), 120), \
            group.lines.get("replay_recorder")
        group.start(player)
        ended = group.wait_required(60)
        assert ended == "player" and group.returncodes()["player"] == 0, group.lines["player"]
        time.sleep(1.0)  # the last states are still being answered
    finally:
        group.stop(order=["controller1", "controller2", "supervisor"])
        probe.close()
    assert group.returncodes()["replay_recorder"] == 0, group.lines["replay_recorder"]

    recorded = values(original, "/torque_command")
    again = values(replayed, "/torque_command")
    assert len(recorded) >= 300
    assert again == recorded                      # the same floats, one for one
    active = values(original, "/supervisor/active_controller")
    assert values(replayed, "/supervisor/active_controller") == active
    for which in (1, 2):
        again_which = commands(replayed, which)
        assert len(again_which) == len(recorded)            # one command per state, from each controller
        # where this controller was the active one, its command is the torque the plant got
        assert ([u for (_, u), a in zip(again_which, active) if a == which]
                == [u for u, a in zip(recorded, active) if a == which])
        # and what the original recorder has of this controller's own topic is the same; it
        # may have matched that writer late on a loaded machine (a fresh clone with a hog
        # once recorded none of controller1/command), so it can be a tail of the run
        original_which = commands(original, which)
        assert original_which == again_which[len(again_which) - len(original_which):]
