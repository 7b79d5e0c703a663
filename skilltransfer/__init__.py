"""skilltransfer: pretrain maximum-entropy skills with Soft Q-Learning and transfer them."""

__version__ = "0.1.0"

from skilltransfer.envs import make_env

__all__ = ["make_env", "__version__"]
