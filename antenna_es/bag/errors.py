"""Exceptions of the bag package.  Messages name the bag path, file or topic."""
from __future__ import annotations

from antenna_es.errors import AntennaEsError


class BagError(AntennaEsError):
    """A bag cannot be written, read or recovered (the message says which and why)."""


class TruncatedBagError(BagError):
    """An MCAP file has no valid summary/footer: the recording was cut short.

    The message tells the user to run ``antenna-es bag recover DIR``.
    """
