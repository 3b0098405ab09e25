"""catmouse: a multi-agent cat-and-mouse benchmark on pymunk physics.

``import catmouse.env`` for the environment (``catmouse.env.parallel_env(**overrides)``).
"""

__version__ = "0.1.0"

from catmouse.wrappers import registration as _registration  # noqa: E402,F401  registers the Gymnasium ids (catmouse/<task>)
