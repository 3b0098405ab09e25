"""The one install hint for an optional part of catmouse (a pip extra).

The distribution is ``catmouse-bench`` (``catmouse`` on PyPI is an unrelated package); the import
name is ``catmouse``. Every message that tells a user to install an extra uses :func:`install_hint`,
so it works from the registry and from a clone alike.
"""

from __future__ import annotations

DISTRIBUTION = "catmouse-bench"
"""The name pip knows catmouse by."""

RL_MODULES = ("torch", "torchrl", "tensordict")
"""What the ``rl`` extra installs; a module that imports them at module level raises
:func:`missing_rl` without them."""


def install_hint(extra: str) -> str:
    """``pip install 'catmouse-bench[EXTRA]'`` and its from-a-clone twin, as one phrase."""
    return f"pip install '{DISTRIBUTION}[{extra}]' (from a clone: pip install -e '.[{extra}]')"


def missing_rl(module: str, error: ModuleNotFoundError) -> ModuleNotFoundError:
    """The error for ``module`` imported without torch, torchrl or tensordict (``error``, raised by
    its module-level import of them): it names the ``rl`` extra. Raise it ``from error``."""
    missing = (error.name or "torch").partition(".")[0]
    return ModuleNotFoundError(f"{module} needs {missing}, which the 'rl' extra installs: "
                               f"{install_hint('rl')}",
                               name=error.name)
