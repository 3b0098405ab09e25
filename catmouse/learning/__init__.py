"""What learning needs below the envs: the table index (:mod:`~catmouse.learning.discretize`), the
Q-table file (:mod:`~catmouse.learning.qtable`), supervised training
(:mod:`~catmouse.learning.supervised`) and the cat-motion predictor
(:mod:`~catmouse.learning.predictor`). Torch is imported only by the modules that need it.
"""
