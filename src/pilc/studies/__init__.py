"""The paper's case studies as data plus builders.

* :mod:`pilc.studies.chemical` - the chemical-process simulation of Sec. 5.
* :mod:`pilc.studies.robot` - the two-input two-output robot study of Sec. 6.
"""

from pilc.studies import chemical, robot

__all__ = ["chemical", "robot"]
