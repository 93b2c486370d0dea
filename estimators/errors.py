"""Errors of the estimator language and its back-ends.

All derive from :class:`etasl.errors.SpecError`, so the ``etasl`` command reports them without a
traceback. Each message names what is wrong: the Meas or Estimator and its field, or the row and
column of a data file.
"""

from __future__ import annotations

from etasl.errors import SpecError


class EstimatorSpecError(SpecError):
    """A Meas{} or Estimator{} declaration is wrong (names the declaration and the field)."""


class DataError(SpecError):
    """A data file of robot values and measurements is wrong (names the row and the column)."""


class SimulationError(SpecError):
    """Measurements cannot be simulated (e.g. the constraints cannot be satisfied at a row)."""


class UpdateRejected(SpecError):
    """An online measurement update was refused (a non-finite result, or an outlier beyond the gate);
    the estimator keeps its prediction."""
