"""wbc-dmp: real-time temporal adaptation of DMPs for moving targets, on a simulated UR5.

Subpackages: :mod:`wbc_dmp.dmp` (the paper's DMP; its step compiled by Cython where it can be), :mod:`wbc_dmp.robot` (UR5 plant),
:mod:`wbc_dmp.control` (limits, PID, ProxQP TSID), :mod:`wbc_dmp.sim` (scenarios, closed loop),
:mod:`wbc_dmp.analysis` (python-control, stability checks), :mod:`wbc_dmp.viz` (meshcat),
:mod:`wbc_dmp.studies` (the paper's figures and tables). :func:`data_path` finds the shipped robot,
controller and demonstration files (``models/``, ``controllers/``), in a checkout or an installed wheel.
"""

from ._resources import data_path

__version__ = "0.1.0"
__all__ = ["data_path", "__version__"]
