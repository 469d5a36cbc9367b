"""The onset/end rule now lives in :mod:`shared.motion_segmentation` (the operator station's ``teleop record``
cuts demonstrations with the same rule the robot applies online); re-exported here for existing imports."""

from shared.motion_segmentation import MotionSegmenter, SegmentationConfig, SegmentEvent, find_motion

__all__ = ["SegmentationConfig", "SegmentEvent", "MotionSegmenter", "find_motion"]
