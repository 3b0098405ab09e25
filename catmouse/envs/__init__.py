"""The environments built on the core: :mod:`~catmouse.envs.single` (one world, PettingZoo; users
import it as ``catmouse.env``) and :mod:`~catmouse.envs.batched` (N worlds in one call).
"""
