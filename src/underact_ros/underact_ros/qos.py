"""The QoS profile of the graph's topics."""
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
