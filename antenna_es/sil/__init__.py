"""``antenna-es run``: one SIL experiment as a graph of node processes, recorded to a bag.

What a launch file plus ``ros2 bag record`` would do, with bounded waits:

1. the scenario (``config/scenarios/<name>.yaml``) gives every node's
   parameters; ``-p node.param:=value`` overrides them; one params file per
   node (``node: ros__parameters: ...``) is written to the log directory;
2. ``bag_recorder``, ``signal_source``, ``es_controller`` and ``plant_simulator``
   start as OS processes in an isolated ROS domain (:class:`antenna_es.launch.Graph`);
   the plant starts ``paused`` and publishes ``/clock``; the others use sim time;
3. once the graph is connected (the recorder subscribed to every recorded
   topic, the plant's peers there) the plant is unpaused through its parameter
   service; progress (sim time, real-time factor) from its ``/diagnostics``
   goes to stderr about once a second;
4. the plant stops by itself after ``duration`` s of sim time; every other node
   gets SIGINT (the recorder last) and every exit code is checked;
5. the summary comes from the bag (``antenna_es.analysis``).

A node that exits early or a graph that never connects fails the run at once
with that node's output; a bad parameter value is rejected by the node at
start and reported here (exit 2).
"""
from antenna_es.sil.monitor import Monitor
from antenna_es.sil.params import (
                                   LOCKSTEP_BUSY_WAIT,
                                   LOCKSTEP_CLOCK_EVERY,
                                   NODES,
                                   REALTIME_BUSY_WAIT,
                                   REALTIME_RT_PRIORITY,
                                   RECORD_TOPICS,
                                   RECORDER,
                                   node_param_names,
                                   node_parameters,
                                   parse_override,
                                   write_params_file,
)
from antenna_es.sil.placement import cpu_layout
from antenna_es.sil.run import (
                                   CONNECT_TIMEOUT,
                                   PHASES,
                                   STALL_TIMEOUT,
                                   STOP_TIMEOUT,
                                   RunConfig,
                                   RunResult,
                                   default_out,
                                   recorder_available,
                                   run_sil,
)
from antenna_es.sil.summary import bag_summary, format_summary

__all__ = ['CONNECT_TIMEOUT', 'LOCKSTEP_BUSY_WAIT', 'PHASES', 'LOCKSTEP_CLOCK_EVERY', 'NODES', 'REALTIME_BUSY_WAIT',
           'REALTIME_RT_PRIORITY', 'RECORD_TOPICS', 'RECORDER', 'STALL_TIMEOUT', 'STOP_TIMEOUT', 'Monitor', 'RunConfig',
           'RunResult', 'bag_summary', 'cpu_layout', 'default_out', 'format_summary', 'node_param_names',
           'node_parameters', 'parse_override', 'recorder_available', 'run_sil', 'write_params_file']
