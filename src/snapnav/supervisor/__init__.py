"""The supervisor (thesis ch. 5): teach, localize, repeat, double check and reverse recovery.

A pure state machine fed one homing result at a time with the time passed in; see
:mod:`snapnav.supervisor.supervisor` for the calling sequence and ``docs/supervisor.md`` for the
transition table.
"""

from snapnav.supervisor.arrival import ArrivalDetector, FlatteningArrival, ThresholdArrival
from snapnav.supervisor.config import (
    DenseConfig,
    LocalizationConfig,
    SparseConfig,
    SupervisorConfig,
)
from snapnav.supervisor.localize import (
    Candidate,
    LocalizationResult,
    localize_magnitudes,
    median_filter,
    scatter_magnitudes,
)
from snapnav.supervisor.states import (
    TRANSITIONS,
    Drive,
    Event,
    EventLog,
    SupervisorState,
    Trigger,
    next_state,
)
from snapnav.supervisor.supervisor import (
    LocalizationRequest,
    Supervisor,
    SupervisorStep,
    Target,
    TeachStep,
)
from snapnav.supervisor.teach import NodeRecord

__all__ = [
    "TRANSITIONS",
    "ArrivalDetector",
    "Candidate",
    "DenseConfig",
    "Drive",
    "Event",
    "EventLog",
    "FlatteningArrival",
    "LocalizationConfig",
    "LocalizationRequest",
    "LocalizationResult",
    "NodeRecord",
    "SparseConfig",
    "Supervisor",
    "SupervisorConfig",
    "SupervisorState",
    "SupervisorStep",
    "Target",
    "TeachStep",
    "ThresholdArrival",
    "Trigger",
    "localize_magnitudes",
    "median_filter",
    "next_state",
    "scatter_magnitudes",
]
