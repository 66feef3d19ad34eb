"""Bags: rosbag2 MCAP recordings written and read."""
from dmp_hfpc.io.bag import (ROSBAG2_VERSION, MCAP_MAGIC, FLUSH_PERIOD, RECOVERED_KEY, BagError,
    make_typestore, register_msg_dir, reliable_qos, BagWriter, find_mcap, BagMessage, read_messages,
    get_types_from_msg_bundle, topic_counts, unfinished, recovery, Reindexed, reindex)

__all__ = [
    'ROSBAG2_VERSION', 'MCAP_MAGIC', 'FLUSH_PERIOD', 'RECOVERED_KEY', 'BagError', 'make_typestore',
    'register_msg_dir', 'reliable_qos', 'BagWriter', 'find_mcap', 'BagMessage', 'read_messages',
    'get_types_from_msg_bundle', 'topic_counts', 'unfinished', 'recovery', 'Reindexed', 'reindex',
]
