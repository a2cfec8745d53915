"""Equipment: the I/O protocol, the simulated arm and other backends."""
from .protocol import (STATUS_CURRENT_LIMIT, STATUS_DA_SATURATED, STATUS_DEVICE_FAULT, STATUS_OK,
                       Equipment, Reading, angle_to_counts, counts_to_angle)

__all__ = ["Equipment", "Reading", "counts_to_angle", "angle_to_counts", "STATUS_OK",
           "STATUS_CURRENT_LIMIT", "STATUS_DA_SATURATED", "STATUS_DEVICE_FAULT"]
