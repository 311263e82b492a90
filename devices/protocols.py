"""The device interfaces drivers implement (defined by the core, which drives them)."""

from armcal.acquisition.device_interfaces import (
    Camera,
    CameraSettings,
    DeviceResult,
    Frame,
    JointReading,
    MoveState,
    MoveStatus,
    Robot,
)

__all__ = [
    "Camera",
    "CameraSettings",
    "DeviceResult",
    "Frame",
    "JointReading",
    "MoveState",
    "MoveStatus",
    "Robot",
]
