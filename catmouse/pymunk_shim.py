"""The one place where catmouse reaches below pymunk's public API: setting and reading bodies in
the physics tick loop.

Why: through pymunk's public API one env step (5 ticks, 2 bodies) spends about 11 µs of its
~55 µs setting forces and reading positions, because ``body.force = f`` goes through pymunk's
``__setattr__`` mixin and a property (about 1 µs each; chipmunk's own call takes 0.25 µs), and
``body.position`` builds a ``Vec2d``. The functions below make exactly the chipmunk calls those
properties make (``Body.force``'s setter calls ``cpBodySetForce(body._body, f)``; its
``position`` and ``velocity`` getters call ``cpBodyGetPosition`` and ``cpBodyGetVelocity``), on
bodies made and added with pymunk's public API, so nothing is hidden from pymunk: the space's
``bodies``, ``shapes`` and queries stay whole. Everything else — building the world, stepping
the space (``Space.step``, with its locking and bookkeeping), clamping a body — uses the public API.

What it uses is checked when this module is imported; if a pymunk release moved any of it, the
import fails with an error that says so (pyproject pins pymunk to the tested minor version).
"""

from __future__ import annotations

import pymunk

_TESTED = "7.4"

try:
    from pymunk._chipmunk import lib as _lib

    _set_force, _get_position, _get_velocity = _lib.cpBodySetForce, _lib.cpBodyGetPosition, _lib.cpBodyGetVelocity
    _probe = pymunk.Body(1.0, 1.0)
    _probe.position = (1.0, 2.0)
    _set_force(_probe._body, (3.0, 4.0))
    if tuple(_probe.force) != (3.0, 4.0) or (_get_position(_probe._body).x, _get_position(_probe._body).y) != (1.0, 2.0):
        raise AttributeError("cpBodySetForce / cpBodyGetPosition do not act on Body._body")
    del _probe
except (ImportError, AttributeError) as e:  # pragma: no cover - only with an untested pymunk
    raise ImportError(f"catmouse.pymunk_shim: pymunk {pymunk.version} no longer has what catmouse's tick loop "
                      f"calls ({e}); catmouse is tested with pymunk {_TESTED}.x: pip install 'pymunk~={_TESTED}.0'") from e


def handle(body: pymunk.Body):
    """The chipmunk body behind a pymunk ``Body`` (what its properties pass to chipmunk)."""
    return body._body


set_force = _set_force
"""``set_force(h, force)``: ``body.force = force`` for the body of handle `h` (chipmunk's
``cpBodySetForce`` itself, called in the tick loop: no Python frame in between)."""


def state(h) -> tuple:
    """``(*body.position, *body.velocity)`` for the body of handle `h`."""
    p, v = _get_position(h), _get_velocity(h)
    return p.x, p.y, v.x, v.y
