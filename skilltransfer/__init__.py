"""skilltransfer: pretrain maximum-entropy skills with Soft Q-Learning and transfer them."""

import ctypes.util
import os

__version__ = "0.1.0"


def _choose_gl_backend() -> None:
    """Headless machines: pick an offscreen MuJoCo GL backend before dm_control is imported.

    Without this dm_control tries GLFW first and warns that there is no display. An explicit
    MUJOCO_GL (or a DISPLAY) is always respected.
    """
    if "MUJOCO_GL" in os.environ or os.environ.get("DISPLAY"):
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return


_choose_gl_backend()

from skilltransfer.envs import make_env  # noqa: E402  (after the GL choice)

# Imported on first use, so that `import skilltransfer` (and the CLI) stays light: the policy
# and training entry points pull in torch, the Gymnasium view pulls in gymnasium.
_LAZY = {
    "load_policy": "skilltransfer.policy",
    "Policy": "skilltransfer.policy",
    "pretrain": "skilltransfer.api",
    "finetune": "skilltransfer.api",
    "make_gym_env": "skilltransfer.gym_env",
}

__all__ = ["Policy", "finetune", "load_policy", "make_env", "make_gym_env", "pretrain"]
__all__ += ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'skilltransfer' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
