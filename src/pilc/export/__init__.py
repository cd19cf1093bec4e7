"""A law's along-trial controller for a real-time target: C99 source (:func:`pilc.export.to_c`) and its feedforward.

The learning stays on the workstation, between trials; the controller that
runs at the sample rate (the law's :class:`~pilc.laws.description.LTIController`
and its watchdog) is emitted exactly, with a fixed interface
(:mod:`pilc.export.c_code`, docs/realtime.md).
"""

from pilc.export.c_code import CExport, feedforward, to_c

__all__ = ["to_c", "feedforward", "CExport"]
