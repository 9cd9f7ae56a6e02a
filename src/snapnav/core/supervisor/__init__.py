"""The supervisor (thesis ch. 5): teach, localize, repeat, double check and reverse recovery.

A pure state machine fed one homing result at a time with the time passed in; see
:mod:`snapnav.core.supervisor.supervisor` for the calling sequence and ``docs/supervisor.md`` for
the transition table.
"""

from snapnav.core.supervisor.arrival import ArrivalDetector, FlatteningArrival, ThresholdArrival
from snapnav.core.supervisor.config import DenseConfig, SparseConfig, SupervisorConfig
from snapnav.core.supervisor.states import (
    TRANSITIONS,
    Drive,
    Event,
    EventLog,
    SupervisorState,
    Trigger,
    next_state,
)
from snapnav.core.supervisor.supervisor import (
    LocalizationRequest,
    Supervisor,
    SupervisorStep,
    Target,
    TeachStep,
    TrackingRequest,
)
from snapnav.core.supervisor.teach import NodeRecord

__all__ = [
    "TRANSITIONS",
    "ArrivalDetector",
    "DenseConfig",
    "Drive",
    "Event",
    "EventLog",
    "FlatteningArrival",
    "LocalizationRequest",
    "NodeRecord",
    "SparseConfig",
    "Supervisor",
    "SupervisorConfig",
    "SupervisorState",
    "SupervisorStep",
    "Target",
    "TeachStep",
    "ThresholdArrival",
    "TrackingRequest",
    "Trigger",
    "next_state",
]
