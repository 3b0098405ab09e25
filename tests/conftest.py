import os

from hypothesis import settings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

# Property tests draw the same examples on every run and machine: a test that fails by chance is a
# defect. derandomize=True fixes hypothesis's seed; no example database, so a run does not depend
# on what an earlier run found (a failure found once is pinned with @example in its test); no
# deadline, so a slow host does not fail a test that is correct.
settings.register_profile("catmouse", derandomize=True, database=None, deadline=None)
settings.load_profile("catmouse")
