"""The one place where catmouse reaches below pymunk's public API: the physics tick loop.

Why: through pymunk's public API one env step (5 ticks, 2 bodies) spends about 16 µs of its
~55 µs in pymunk's Python wrappers: ``body.force = f`` goes through pymunk's ``__setattr__``
mixin and a property (about 1 µs; chipmunk's own call takes 0.25 µs), ``body.position`` builds a
``Vec2d``, and ``Space.step`` does its bookkeeping around chipmunk's step (about 0.6 µs a tick).
The functions below make exactly the chipmunk calls those make, on a world built with pymunk's
public API, so nothing is hidden from pymunk: the space's ``bodies``, ``shapes`` and queries stay
whole, and building the world, clamping a body and anything out of the ordinary use the public API.

* :func:`set_force` and :func:`state` are what ``Body.force``'s setter and its ``position`` and
  ``velocity`` getters call (``cpBodySetForce``, ``cpBodyGetPosition``, ``cpBodyGetVelocity`` on
  ``Body._body``).
* :func:`step` is ``Space.step``: chipmunk's ``cpSpaceStep`` under pymunk's lock, whenever pymunk
  has none of its own work around the step — no body added since the last step (pymunk checks its
  mass), no shape removed (pymunk keeps it alive through the step), nothing queued to add or
  remove, no post-step callback. Otherwise it calls ``Space.step``. If a collision callback
  queues such work during the tick, ``Space.step(0.0)`` then does it (chipmunk does not step for
  a zero ``dt``, and pymunk's bookkeeping runs as after any step).

What it uses is checked when this module is imported — the attributes exist, and a probe space
stepped by :func:`step` moves bit for bit as one stepped by ``Space.step`` — and if a pymunk
release changed any of it, the import fails with an error that says so (pyproject pins pymunk
to the tested minor version).
"""

from __future__ import annotations

import pymunk

_TESTED = "7.4"


def handle(body: pymunk.Body):
    """The chipmunk body behind a pymunk ``Body`` (what its properties pass to chipmunk)."""
    return body._body


def state(h) -> tuple:
    """``(*body.position, *body.velocity)`` for the body of handle `h`."""
    p, v = _get_position(h), _get_velocity(h)
    return p.x, p.y, v.x, v.y


def step(space: pymunk.Space, dt: float) -> None:
    """``space.step(dt)`` (see the module's docstring for when it is chipmunk's step itself)."""
    if space._bodies_to_check or space._removed_shapes or space._add_later or space._remove_later \
            or space._post_step_callbacks:
        space.step(dt)
        return
    space._locked = True
    try:
        _space_step(space._space, dt)
    finally:
        space._locked = False
    if space._add_later or space._remove_later or space._post_step_callbacks:
        space.step(0.0)


def _probe() -> None:
    """Two spaces with a falling disc on a floor, one stepped by :func:`step`, one by pymunk."""
    runs = []
    for stepper in (step, pymunk.Space.step):
        space = pymunk.Space()
        space.gravity = (0.0, -9.81)
        space.add(pymunk.Segment(space.static_body, (-5, 0), (5, 0), 0.1))
        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0, 0.2))
        body.position = (0.0, 0.5)
        space.add(body, pymunk.Circle(body, 0.2))
        space.step(0.01)  # the bookkeeping of the first step is pymunk's either way
        for t in range(60):
            set_force(handle(body), (float(t % 7), 0.0))
            stepper(space, 0.01)
        runs.append(state(handle(body)) + (body.angle,))
    if runs[0] != runs[1]:
        raise AttributeError(f"a space stepped through the shim moved otherwise than pymunk's step: {runs}")


try:
    from pymunk._chipmunk import lib as _lib

    _set_force, _get_position, _get_velocity = (_lib.cpBodySetForce, _lib.cpBodyGetPosition,
                                                _lib.cpBodyGetVelocity)
    _space_step = _lib.cpSpaceStep
    set_force = _set_force
    """``set_force(h, force)``: ``body.force = force`` for the body of handle `h` (chipmunk's
    ``cpBodySetForce`` itself: no Python frame in the tick loop)."""
    _probe()
except (ImportError, AttributeError) as e:  # pragma: no cover - only with an untested pymunk
    raise ImportError(f"catmouse.core.pymunk_shim: pymunk {pymunk.version} no longer has what "
                      f"catmouse's tick loop calls ({e}); catmouse is tested with pymunk {_TESTED}.x: "
                      f"pip install 'pymunk~={_TESTED}.0'") from e
