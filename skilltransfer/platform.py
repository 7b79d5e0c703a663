"""Process-wide settings, applied by the entry points (the CLI, the first environment built)
rather than as a side effect of importing the package."""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend() -> str | None:
    """Headless machines: pick an offscreen MuJoCo GL backend before dm_control is imported.

    Without this dm_control tries GLFW first and warns that there is no display. An explicit
    MUJOCO_GL (or a DISPLAY) is always respected. Returns the backend now in effect, if any.
    """
    if "MUJOCO_GL" in os.environ or os.environ.get("DISPLAY"):
        return os.environ.get("MUJOCO_GL")
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return backend
    return None
