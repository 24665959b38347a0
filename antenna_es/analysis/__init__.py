"""Metrics and figures of runs, from core results or (through a bag adapter) from bags.

Pure functions on numpy arrays; nothing here imports rclpy or reads bags.
:mod:`antenna_es.analysis.metrics` needs numpy only; the figures in
:mod:`antenna_es.analysis.figures` need matplotlib (imported on first use,
Agg backend, no display).
"""
from antenna_es.analysis.metrics import (
                                         AnalysisError,
                                         convergence_time,
                                         final_error,
                                         format_table,
                                         fraction_within,
                                         latency_stats,
                                         pointing_error,
                                         pointing_loss_db,
                                         power_loss_stats,
                                         rate_stats,
                                         rms_error,
                                         summarize,
                                         summarize_result,
                                         topic_stats,
                                         torque_stats,
)

__all__ = [
    'AnalysisError', 'convergence_time', 'final_error', 'format_table', 'fraction_within',
    'latency_stats', 'pointing_error', 'pointing_loss_db', 'power_loss_stats', 'rate_stats', 'rms_error', 'summarize',
    'summarize_result', 'topic_stats', 'torque_stats',
]
