"""The closed loop: settings, the run itself and what it records."""

from .record import Record, StagedRecord, concat_records
from .run import LoopDiverged, Sensor, limit_strain, simulate
from .settings import LoopSettings

__all__ = [
    "LoopDiverged",
    "LoopSettings",
    "Record",
    "Sensor",
    "StagedRecord",
    "concat_records",
    "limit_strain",
    "simulate",
]
