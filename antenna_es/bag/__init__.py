"""rosbag2-format (Jazzy, MCAP storage) bag writing, reading and recovery.

No rclpy import: messages arrive and leave as CDR bytes.
"""
from antenna_es.bag.errors import BagError, TruncatedBagError
from antenna_es.bag.reader import BagReader, RawMessage, TopicInfo
from antenna_es.bag.recover import RecoveryReport, recover, scan_mcap
from antenna_es.bag.writer import BagWriter

__all__ = ['BagError', 'BagReader', 'BagWriter', 'RawMessage', 'RecoveryReport', 'TopicInfo',
           'TruncatedBagError', 'recover', 'scan_mcap']
