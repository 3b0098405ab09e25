"""Drawing the room: Pillow for ``rgb_array`` (no window, no pygame), pygame for ``human``.

:func:`save_episode` writes frames to a GIF (Pillow) or an MP4 (imageio with ffmpeg, where it is
installed).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from catmouse.core.extras import install_hint
from catmouse.core.layouts import Box

PX_PER_M = 160
MARGIN = 12
LEGEND = 22
"""Pixels of the legend strip under the room."""
FLOOR = (236, 229, 214)
WALL = (90, 80, 70)
FURNITURE = (150, 111, 80)
KEEP_OUT = (230, 140, 140)
CAT = (232, 140, 40)
TOY_MOUSE = (110, 110, 120)
TOY_DOT = (230, 20, 20)
TRAIL_CAT = (240, 190, 130)
TRAIL_TOY = (170, 170, 180)


class Renderer:
    def __init__(self, cfg, human: bool = False, px_per_m: int = PX_PER_M):
        self.cfg = cfg
        self.k = px_per_m
        self.w = int(round(cfg.room.width * px_per_m)) + 2 * MARGIN
        self.room_h = int(round(cfg.room.height * px_per_m))
        self.h = self.room_h + 2 * MARGIN + LEGEND
        self.human = human
        self._screen = None
        self._clock = None

    def to_px(self, x: float, y: float) -> tuple:
        """Room metres -> pixel (column, row); y points up in the room, down in the image."""
        return (MARGIN + x * self.k, MARGIN + self.room_h - y * self.k)

    def to_m(self, px: float, py: float) -> tuple:
        """Pixel (column, row) -> room metres: the inverse of :meth:`to_px` (not clipped to the room)."""
        return ((px - MARGIN) / self.k, (MARGIN + self.room_h - py) / self.k)

    def frame(self, st) -> np.ndarray:
        """The state drawn as a uint8 (H, W, 3) array."""
        cfg = self.cfg
        img = Image.new("RGB", (self.w, self.h), WALL)
        d = ImageDraw.Draw(img)
        d.rectangle([self.to_px(0, cfg.room.height), self.to_px(cfg.room.width, 0)], fill=FLOOR)
        for poly in cfg.room.keep_out:
            d.polygon([self.to_px(x, y) for x, y in poly], fill=KEEP_OUT)
        for s in st.shapes:
            if isinstance(s, Box):
                x0, y0, x1, y1 = s.bounds
                d.rectangle([self.to_px(x0, y1), self.to_px(x1, y0)], fill=FURNITURE)
            else:
                self._disc(d, s.x, s.y, s.r, FURNITURE)
        n = st.n_cats
        if len(st.trail) > 1:
            for i in range(n + 1):
                pts = [self.to_px(*p[i]) for p in st.trail]
                d.line(pts, fill=TRAIL_TOY if i == n else TRAIL_CAT, width=2)
        toy_r = cfg.toy_body.radius
        if cfg.toy == "dot":  # drawn larger than it is, with a halo, so it can be seen
            self._disc(d, st.x[n], st.y[n], 0.045, (255, 200, 200))
            self._disc(d, st.x[n], st.y[n], 0.025, TOY_DOT)
        else:
            self._disc(d, st.x[n], st.y[n], toy_r, TOY_MOUSE)
        r = cfg.cat_body.radius
        for c in range(n):
            x, y, h = st.x[c], st.y[c], st.heading[c]
            self._disc(d, x, y, r, CAT)
            d.line([self.to_px(x, y), self.to_px(x + 1.3 * r * math.cos(h), y + 1.3 * r * math.sin(h))],
                   fill=(60, 30, 0), width=3)
            # tiredness bar above the cat: green -> red as it fills
            frac = min(max(st.tiredness[c] / cfg.energy.threshold, 0.0), 1.0)
            bx0, by = self.to_px(x - r, y + r + 0.06)
            bx1, _ = self.to_px(x + r, y + r + 0.06)
            d.rectangle([bx0, by - 3, bx1, by + 3], fill=(255, 255, 255))
            d.rectangle([bx0, by - 3, bx0 + (bx1 - bx0) * frac, by + 3],
                        fill=(int(255 * frac), int(200 * (1 - frac)), 40))
        self._legend(d)
        return np.asarray(img, dtype=np.uint8)

    def _legend(self, d):
        """The strip under the room: what each mark means."""
        y = self.room_h + 2 * MARGIN + LEGEND // 2
        d.rectangle([0, y - LEGEND // 2, self.w, self.h], fill=(250, 248, 243))
        x = 8
        dot = self.cfg.toy == "dot"
        items = [("disc", CAT, "cat (line: heading)"), ("bar", None, "tiredness (full: tired)"),
                 ("disc", TOY_DOT if dot else TOY_MOUSE, "laser dot" if dot else "toy mouse"),
                 ("box", FURNITURE, "furniture")]
        if self.cfg.room.keep_out:
            items.append(("box", KEEP_OUT, "keep-out"))
        for kind, colour, text in items:
            if kind == "disc":
                d.ellipse([x, y - 5, x + 10, y + 5], fill=colour)
                x += 14
            elif kind == "bar":
                for k in range(20):
                    f = k / 19
                    d.line([x + k, y - 3, x + k, y + 3], fill=(int(255 * f), int(200 * (1 - f)), 40))
                x += 24
            else:
                d.rectangle([x, y - 5, x + 10, y + 5], fill=colour)
                x += 14
            d.text((x, y - 6), text, fill=(40, 40, 40))
            x += int(d.textlength(text)) + 16

    def _disc(self, d, x, y, r, fill):
        x0, y0 = self.to_px(x - r, y + r)
        x1, y1 = self.to_px(x + r, y - r)
        d.ellipse([x0, y0, x1, y1], fill=fill)

    def draw(self, st):
        arr = self.frame(st)
        if not self.human:
            return arr
        import pygame  # lazily: only the human mode needs a window

        if self._screen is None:
            pygame.init()
            self._screen = pygame.display.set_mode((self.w, self.h))
            pygame.display.set_caption("catmouse")
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(arr.swapaxes(0, 1))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.cfg.control_hz)
        return None

    def close(self):
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None


def save_episode(frames: Sequence[np.ndarray], path, fps: float = 10.0) -> Path:
    """Write uint8 frames to `path`: ``.gif`` with Pillow, ``.mp4`` with imageio-ffmpeg.

    The file is written to a temporary name and renamed, so a crash never leaves half a file;
    missing folders on the way are made.
    """
    path = Path(path)
    if not frames:
        raise ValueError(f"save_episode({path}): no frames")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    if path.suffix.lower() == ".gif":
        # One palette for the whole episode, from a few frames spread over it: mapping each frame
        # onto it costs ~1 ms, against ~30 ms for Pillow's per-frame median cut.
        arrs = [np.asarray(f, dtype=np.uint8) for f in frames]
        sample = np.concatenate([arrs[i] for i in
                                 np.linspace(0, len(arrs) - 1, min(4, len(arrs))).astype(int)])
        palette = Image.fromarray(sample).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        imgs = [Image.fromarray(a).quantize(palette=palette, dither=Image.Dither.NONE) for a in arrs]
        imgs[0].save(tmp, save_all=True, append_images=imgs[1:], duration=int(round(1000 / fps)), loop=0)
    elif path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as e:
            raise RuntimeError(f"MP4 needs the 'video' extra: {install_hint('video')}") from e
        with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1) as w:
            for f in frames:
                w.append_data(np.asarray(f, dtype=np.uint8))
    else:
        raise ValueError(f"save_episode({path}): the suffix must be .gif or .mp4")
    os.replace(tmp, path)
    return path


def record_episode(env, policy, path, seed=None, max_steps=None, fps=None) -> Path:
    """Roll one episode of `env` (render_mode="rgb_array") with ``policy(obs) -> actions`` and
    save it with :func:`save_episode`."""
    if env.render_mode != "rgb_array":
        raise ValueError(f"record_episode: env.render_mode={env.render_mode!r}, needs 'rgb_array'")
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    steps = 0
    while env.agents and (max_steps is None or steps < max_steps):
        obs, *_ = env.step(policy(obs))
        frames.append(env.render())
        steps += 1
    return save_episode(frames, path, fps or env.config.control_hz)
