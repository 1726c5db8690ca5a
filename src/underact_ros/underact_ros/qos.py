"""The QoS profile of the graph's topics, and the Fast DDS writer profile that makes reliable
acknowledgements quick."""
from __future__ import annotations


def reliable_qos(depth: int = 5000, latched: bool = False):
    """Reliable, keep-last `depth`.  The deep default matters for publishers: a reliable
    writer overwrites samples a slow reader (a recorder, a test collector) has not yet
    acknowledged once its history is full, so 5000 samples (5 s at 1 kHz) of slack keep
    a reader that falls behind for a while from losing anything."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


HEARTBEAT_PERIOD_NS = 20_000_000
NACK_SUPPRESSION_NS = 5_000_000
ANNOUNCEMENT_PERIOD_NS = 500_000_000
_WRITER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by underact (underact_ros.qos.quick_acknowledgements): Fast DDS's default writer,
     with a heartbeat every {period_ms:g} ms instead of every 3 s, and NACKs of a sample
     ignored for {suppression_ms:g} ms after it is sent instead of 0; and its default
     participant, which announces itself every {announcement_ms:g} ms instead of every 3 s -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="underact_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>{announcement_ns}</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="underact_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>{period_ns}</nanosec></heartbeatPeriod>
      <nackSupressionDuration><sec>0</sec><nanosec>{suppression_ns}</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
"""


def quick_acknowledgements(environ=None) -> str | None:
    """Before rclpy.init: give this process's Fast DDS writers a 20 ms heartbeat period and
    a 5 ms NACK suppression, and its participant a 0.5 s announcement period.

    A reliable reader acknowledges only when the writer's heartbeat asks, every 3 s by
    default, so each Publisher.wait_for_all_acked() (the lockstep control process's flow
    control, the end of a run) took up to 3 s: a 3000-sample lockstep run spent 18 of its
    21 s waiting.  With Fast DDS's suppression of 0, every sample sent woke the writer's
    event thread at once, per reader, to mark it unacknowledged: 24-26 us of CPU per 1 kHz
    lockstep sample in each graph node, 6-9 us with 5 ms (the README).  A lost sample's
    repair can wait those 5 ms.

    A participant announces itself to the peers it does not know every 3 s by default, and a
    newcomer's own first announcements reach only some of the participants on the host (Fast
    DDS sends them to the first few participant ports): a short-lived `underact topic list`
    then learnt of some of a graph's nodes up to 2.5 s after it started (2 calls in 6 listed
    none of them after 1.5 s).  Announced every 0.5 s, every node is known within about
    0.1-0.5 s (README, the CLI guide).  Nothing else changes.  A profiles file the user chose
    (FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE), or another RMW, is
    left alone.  Returns the file now in use by this process, or None."""
    import os
    import tempfile
    env = os.environ if environ is None else environ
    if env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return None
    if env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return None
    text = _WRITER_PROFILE.format(period_ms=HEARTBEAT_PERIOD_NS / 1e6, period_ns=HEARTBEAT_PERIOD_NS,
                                  suppression_ms=NACK_SUPPRESSION_NS / 1e6, suppression_ns=NACK_SUPPRESSION_NS,
                                  announcement_ms=ANNOUNCEMENT_PERIOD_NS / 1e6, announcement_ns=ANNOUNCEMENT_PERIOD_NS)
    path = os.path.join(tempfile.gettempdir(),
                        f"underact-fastdds-{os.getuid()}-{HEARTBEAT_PERIOD_NS}-{NACK_SUPPRESSION_NS}-"
                        f"{ANNOUNCEMENT_PERIOD_NS}.xml")
    try:
        with open(path) as f:
            current = f.read()
    except OSError:
        current = None
    if current != text:
        try:
            tmp = f"{path}.{os.getpid()}"
            with open(tmp, "w") as f:
                f.write(text)
            os.replace(tmp, path)       # atomic: a process starting beside us reads a whole file
        except OSError:
            return None                 # no temp dir: Fast DDS's defaults, slower acks
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = path
    return path
