"""Transitional: plant_simulator and es_controller still import StepTrace from here; it lives in
:mod:`antenna_es.nodes._trace`.  Delete this module when the nodes take it from there (issue 14)."""
from antenna_es.nodes._trace import SEND, SENT, TAKEN, StepTrace

__all__ = ['SEND', 'SENT', 'StepTrace', 'TAKEN']
