"""Robot station: simulated iCub, whole-body controller, predictor, blending, cameras.

MuJoCo fixes its offscreen GL backend when it is first imported, so the backend is chosen here, before any
robot-station module can import mujoco (``MUJOCO_GL`` from the environment wins; see
:func:`robot_station.cameras.select_gl_backend`).
"""

import ctypes.util as _ctypes_util
import os as _os

if "MUJOCO_GL" not in _os.environ:
    _os.environ["MUJOCO_GL"] = "egl" if _ctypes_util.find_library("EGL") else "osmesa"
