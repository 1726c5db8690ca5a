"""underact_bag: record runs of the underact graph to MCAP, replay them, analyse them."""
__version__ = "0.1.0"
