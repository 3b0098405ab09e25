"""The simulation core: configs and derived values, the plain state, rooms, pymunk physics, range
sensors, the rules (on floats and on numpy arrays), observations and the episode ledger.

It imports nothing of catmouse above it (see ARCHITECTURE.md); only the modules are here, import
each by its path (``from catmouse.core.config import EnvConfig``).
"""
