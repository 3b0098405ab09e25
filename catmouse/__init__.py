"""catmouse: a multi-agent cat-and-mouse benchmark on pymunk physics.

``import catmouse.env`` for the environment (``catmouse.env.parallel_env(**overrides)``). The
folders are the layers: see ARCHITECTURE.md.
"""

__version__ = "0.1.0"

from catmouse import _moved  # noqa: E402  old module paths keep importing, with a warning, until 0.3

_moved.install()

# registers the Gymnasium ids (catmouse/<task>)
from catmouse.wrappers import registration as _registration  # noqa: E402,F401
