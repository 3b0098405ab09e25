import numpy as np
import pytest

from catmouse.env import parallel_env
from catmouse.render import CAT, TOY_DOT, Renderer, record_episode, save_episode


def test_rgb_array_draws_cat_and_toy_where_they_are():
    e = parallel_env(render_mode="rgb_array", toy="dot", layout="empty")
    e.reset(seed=0, options={"positions": {"cat_0": (1.0, 1.0), "mouse_0": (3.0, 2.0)}})
    img = e.render()
    r = e._renderer
    assert img.dtype == np.uint8 and img.shape == (r.h, r.w, 3)
    cx, cy = map(int, r.to_px(1.0, 1.0))
    tx, ty = map(int, r.to_px(3.0, 2.0))
    assert tuple(img[cy + 8, cx]) == CAT  # just below the centre (the heading line crosses it)
    assert tuple(img[ty, tx]) == TOY_DOT
    fx, fy = map(int, r.to_px(2.0, 0.3))
    assert tuple(img[fy, fx]) not in (CAT, TOY_DOT)


def test_rgb_array_does_not_import_pygame():
    import subprocess
    import sys
    code = ("import sys; from catmouse.env import parallel_env; e = parallel_env(render_mode='rgb_array');"
            "e.reset(seed=0); e.render(); assert 'pygame' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_human_mode_opens_a_window():
    pytest.importorskip("pygame")
    e = parallel_env(render_mode="human", max_cycles=3)
    e.reset(seed=0)
    e.step({"cat_0": 4, "mouse_0": 4})
    import pygame
    assert pygame.display.get_surface() is not None
    e.close()


def test_episode_to_gif(tmp_path):
    e = parallel_env(render_mode="rgb_array", max_cycles=12)
    path = record_episode(e, lambda obs: {a: 8 for a in obs}, tmp_path / "ep.gif", seed=1)
    from PIL import Image
    with Image.open(path) as im:
        assert im.n_frames >= 2
    with pytest.raises(ValueError, match="suffix"):
        save_episode([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.avi")
