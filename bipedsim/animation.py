"""Animations of a walk, for any model: a stick figure from the model's named points.

    python -m bipedsim animate case3 --steps 3 --out walk.gif [--speed 0.5] [--fps 25]
    python -m bipedsim run braun-nominal --out out/braun --animate       # out/braun/walk.mp4

Each body is drawn as lines from its joint centre to its named points (bipedsim/skeleton.py),
its mass centres as dots; the ground (tilted by the slope), the contact points that carry a
load (circles), their ground reactions (arrows, 0.4 m per body weight), the phase and the
time; the camera follows the floating base.  Frames are at real time times `speed` (frames
at t0 + k speed / fps); the state between samples is interpolated linearly in the coordinates
(the phase is that of the sample before).  MP4 through imageio-ffmpeg (its wheel carries
ffmpeg), GIF through Pillow; matplotlib's Agg canvas renders.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .output import atomic_path
from .skeleton import rot, skeleton

FORMATS = (".mp4", ".gif")
ARROW_PER_WEIGHT = 0.4  # m of arrow per body weight of ground reaction


def check_animation_path(arg, speed: float = 1.0, fps: float = 25.0) -> Path:
    """A writable animation file ending in .mp4 or .gif (a ValueError otherwise): checked before a run."""
    path = Path(arg)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"animation {arg!r}: the file must end in {' or '.join(FORMATS)}")
    if path.is_dir():
        raise ValueError(f"animation {arg!r} is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"animation {arg!r}: {parent} is not a directory")
    for name, v in (("speed", speed), ("fps", fps)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"animation {name} must be a positive number, got {v!r}")
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("MP4 animations need imageio-ffmpeg: pip install 'bipedsim[field]' (or write a .gif)") from None
    return path


def frame_times(t: np.ndarray, speed: float, fps: float) -> np.ndarray:
    """The simulated time of each frame."""
    n = int(math.floor((t[-1] - t[0]) * fps / speed + 1e-9)) + 1
    return t[0] + np.arange(n) * speed / fps


class Animator:
    """Draws frames of `result` (a WalkResult) on one matplotlib figure."""

    def __init__(self, result, model=None, size=(640, 400), dpi: int = 80):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        from .model import load_model

        self.result = result
        self.model = model or load_model(result.model, **dict(result.params))
        self.sk = skeleton(self.model)
        keep = np.append(np.diff(result.t) > 0, True)
        self.t, self.q, self.phase = result.t[keep], result.q[keep], result.phase[keep]
        self.forces = {p: f[keep] for p, f in result.contact_forces.items()}
        self.weight = self.model.total_mass() * float(self.model.params["gravity"])
        slope = float(result.settings.get("slope_deg", result.params.get("slope_deg", 0.0)))
        self.R = rot(math.radians(slope))  # ground-aligned frame -> the picture (horizontal)
        # the camera: the walker's height and a bit of ground in view, centred on the base
        height = max(float(v[1]) for v in self.model.point_positions(self.q[0]).values())
        self.bottom, self.top = -0.12 * height, 1.12 * height
        self.view = (self.top - self.bottom) * size[0] / size[1]
        self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_aspect("equal")
        ax.set_axis_off()
        far = np.array([[-1e3, 1e3], [0.0, 0.0]])
        g = self.R @ far
        ax.fill_between(g[0], g[1], g[1] - 5, color="0.85", zorder=0)
        ax.plot(g[0], g[1], color="0.3", lw=1.5, zorder=1)
        self.ticks = ax.plot([], [], "|", color="0.5", ms=6, zorder=1)[0]
        self.lines = {b.name: ax.plot([], [], "-o", lw=3, ms=3, color="tab:blue" if "left" in b.name else
                                      "tab:orange" if "right" in b.name else "0.2", zorder=3)[0] for b in self.sk.bodies}
        self.coms = ax.plot([], [], "o", ms=4, color="k", zorder=4)[0]
        self.contacts = ax.plot([], [], "o", ms=9, mfc="none", mec="tab:red", mew=2, zorder=5)[0]
        self.arrows = []
        self.label = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", family="monospace", fontsize=10)
        ax.text(0.98, 0.96, f"{result.model} {result.case}", transform=ax.transAxes, va="top", ha="right",
                fontsize=10)

    def state(self, tf: float):
        i = int(np.clip(np.searchsorted(self.t, tf, side="right") - 1, 0, len(self.t) - 1))
        j = min(i + 1, len(self.t) - 1)
        w = 0.0 if j == i else (tf - self.t[i]) / (self.t[j] - self.t[i])
        return (1 - w) * self.q[i] + w * self.q[j], i

    def draw(self, tf: float) -> np.ndarray:
        q, i = self.state(tf)
        pos = {k: self.R @ v for k, v in self.model.point_positions(q).items()}
        base = self.R @ q[list(self.sk.base)]
        for b in self.sk.bodies:
            ends = [p for p in b.points if not p.endswith("_com")]
            origin = base if b.parent is None else None
            if origin is None:  # the joint centre: the parent's origin plus the joint's offset
                origin = self._origin(b, q)
            xy = [origin]
            for p in ends:
                xy += [pos[p], origin]
            xy = np.array(xy)
            self.lines[b.name].set_data(xy[:, 0], xy[:, 1])
        com = np.array([pos[p] for b in self.sk.bodies for p in b.points if p.endswith("_com")])
        self.coms.set_data(com[:, 0], com[:, 1])
        for a in self.arrows:
            a.remove()
        self.arrows = []
        on = []
        for p, f in self.forces.items():
            if abs(f[i, 1]) > 1e-6 or abs(f[i, 0]) > 1e-6:
                on.append(pos[p])
                d = self.R @ f[i] / self.weight * ARROW_PER_WEIGHT
                self.arrows.append(self.ax.arrow(pos[p][0], pos[p][1], d[0], d[1], width=0.008, color="tab:red",
                                                 length_includes_head=True, zorder=6))
        on = np.array(on).reshape(-1, 2)
        self.contacts.set_data(on[:, 0], on[:, 1])
        cx = float(base[0])
        self.ax.set_xlim(cx - self.view / 2, cx + self.view / 2)
        self.ax.set_ylim(self.bottom, self.top)
        tick = np.arange(math.floor(cx - self.view), math.ceil(cx + self.view), 0.25)
        g = self.R @ np.vstack([tick, np.zeros_like(tick)])
        self.ticks.set_data(g[0], g[1])
        self.label.set_text(f"t = {tf:6.2f} s\n{self.phase[i]}")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()

    def _origin(self, b, q):
        chain = []
        while b.parent is not None:
            chain.append(b)
            b = self.sk.body(b.parent)
        r = q[list(self.sk.base)].astype(float)
        for c in reversed(chain):
            p = self.sk.body(c.parent)
            r = r + rot(self.sk.sign * q[p.index]) @ c.joint_in_parent
        return self.R @ r


def animate(result, path, speed: float = 1.0, fps: float = 25.0, size=(640, 400), model=None) -> dict:
    """Write the animation of `result` to `path` (.mp4 or .gif), atomically.  Returns
    {"path", "frames", "render_s", "simulated_s"}."""
    import time

    path = check_animation_path(path, speed, fps)
    if len(result.t) < 1:
        raise ValueError("nothing to animate: the result has no samples")
    an = Animator(result, model, size)
    times = frame_times(an.t, speed, fps)
    t0 = time.perf_counter()
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            from PIL import Image

            frames = [Image.fromarray(an.draw(tf)).quantize(colors=64) for tf in times]
            frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                           duration=int(round(1000 / fps)), loop=0, optimize=True)
        else:
            import imageio_ffmpeg

            w = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                            output_params=["-f", "mp4"], macro_block_size=1)
            w.send(None)
            for tf in times:
                w.send(an.draw(tf).tobytes())
            w.close()
    return {"path": path, "frames": len(times), "render_s": time.perf_counter() - t0,
            "simulated_s": float(an.t[-1] - an.t[0])}


def save_frame(result, path, tf: float | None = None, size=(640, 400)) -> Path:
    """One frame (PNG) at simulated time tf (default: the middle of the run)."""
    from PIL import Image

    an = Animator(result, size=size)
    tf = float(an.t[0] + an.t[-1]) / 2 if tf is None else tf
    with atomic_path(Path(path)) as tmp:
        Image.fromarray(an.draw(tf)).save(tmp, format="PNG")
    return Path(path)
