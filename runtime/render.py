"""Offscreen rendering of one episode to a video a browser plays (MP4/H.264 or WebM/VP9).

MuJoCo binds its OpenGL platform (`MUJOCO_GL`) for the whole process when it is first imported,
so the platform is chosen before that (`select_gl`): `MUJOCO_GL` when the user set it, else the
first of EGL (a GPU's driver, or Mesa's `libegl1`) and OSMesa (Mesa's `libosmesa6`) that renders
here, each probed in a child process. `VideoRecorder` is `run_episode`'s `on_step` hook: it
takes a frame every `1 / fps` seconds of simulated time (so the video plays in real time),
without shadows, and streams it to imageio-ffmpeg's ffmpeg as it goes (memory stays bounded
whatever the episode's length). Cameras (`CAMERAS`): `tool` follows the tool point from close
by, `overview` is a fixed view of the whole cell. The container and codec follow the file's
extension (`CODECS`). This module imports neither MuJoCo nor numpy until it renders (`skilang`'s
command line imports it).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import subprocess
import sys
from collections.abc import Generator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from skilang.fileio import error_text, temporary_name

if TYPE_CHECKING:
    import mujoco

#: The offscreen platforms tried, in order, when MUJOCO_GL is not set.
GL_BACKENDS = ("egl", "osmesa")
_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='.1'/></worldbody></mujoco>")
r = mujoco.Renderer(m, 8, 8)
r.update_scene(mujoco.MjData(m))
r.render()
r.close()
"""


class RenderUnavailable(RuntimeError):
    """No offscreen OpenGL platform works on this machine."""


@cache
def probe_gl(backend: str) -> str | None:
    """Why MuJoCo cannot render offscreen with `MUJOCO_GL=backend` here (None: it can).
    Runs in a child process, since the platform is bound for good at MuJoCo's import."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)  # MuJoCo sets it to match MUJOCO_GL
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if r.returncode == 0:
        return None
    lines = [line for line in r.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit status {r.returncode}"


def available_gl() -> tuple[str | None, dict[str, str]]:
    """The offscreen platform to use (MUJOCO_GL when set, else the first of GL_BACKENDS that
    renders here, or None) and why each one tried does not work."""
    chosen = os.environ.get("MUJOCO_GL", "").strip()
    if chosen:
        return chosen, {}
    reasons: dict[str, str] = {}
    for backend in GL_BACKENDS:
        reason = probe_gl(backend)
        if reason is None:
            return backend, reasons
        reasons[backend] = reason
    return None, reasons


def select_gl() -> str:
    """Sets MUJOCO_GL to the platform `available_gl` picks, for MuJoCo's first import in this
    process; returns it.

    Raises:
        RenderUnavailable: no platform works, with each one's reason.
    """
    backend, reasons = available_gl()
    if backend is None:
        why = "; ".join(f"{b}: {r}" for b, r in reasons.items())
        raise RenderUnavailable(
            f"no offscreen OpenGL platform works here ({why}); install Debian's libegl1 (EGL) "
            "or libosmesa6 (OSMesa), or set MUJOCO_GL"
        )
    os.environ["MUJOCO_GL"] = backend
    return backend


#: The cameras `skilang run --camera` offers.
CAMERAS = ("tool", "overview")
#: Frame size (width, height, pixels) of `--video` unless `--video-size` says otherwise.
DEFAULT_SIZE = (640, 480)
#: Bounds of a frame's width and height (pixels); both must be even (4:2:0 chroma subsampling).
MIN_SIDE, MAX_SIDE = 64, 1920
#: The `tool` camera: distance (m) to the point it looks at, azimuth and elevation (degrees,
#: MuJoCo's free camera: azimuth 180 looks along -x, i.e. at the robot from in front of it;
#: elevation < 0 looks down), and the time constant (s) with which that point follows the tool
#: point (a low-pass filter: the view stays calm while a spiral search circles the hole).
TOOL_DISTANCE_M = 0.30
TOOL_AZIMUTH_DEG = 160.0
TOOL_ELEVATION_DEG = -25.0
TOOL_LAG_S = 0.5
_SIZE = re.compile(r"^\s*(\d{1,5})\s*[xX]\s*(\d{1,5})\s*$")


@dataclass(frozen=True)
class Codec:
    """How a container is encoded: `name` (reported), ffmpeg's encoder and its options."""

    name: str
    encoder: str
    options: tuple[str, ...]


#: By file extension: what Chromium's `<video>` plays (docs/runtime.md#rendering). H.264 in
#: MP4 with its index first (`+faststart`: playback starts before the whole file is loaded);
#: VP9 in WebM at constant quality, at libvpx's realtime speed (it keeps up with rendering).
CODECS = {
    ".mp4": Codec(
        "h264", "libx264", ("-preset", "veryfast", "-crf", "23", "-movflags", "+faststart")
    ),
    ".webm": Codec(
        "vp9",
        "libvpx-vp9",
        ("-b:v", "0", "-crf", "33", "-deadline", "realtime", "-cpu-used", "8", "-row-mt", "1"),
    ),
}


class RenderError(RuntimeError):
    """The offscreen renderer or the video encoder failed while recording."""


def video_codec(path: str) -> Codec:
    """The codec of a video file, from its extension.

    Raises:
        ValueError: neither `.mp4` nor `.webm`."""
    codec = CODECS.get(Path(path).suffix.lower())
    if codec is None:
        raise ValueError(
            f"--video {path}: the file must end in {' or '.join(CODECS)} (the container and "
            "codec follow the extension)"
        )
    return codec


def parse_size(text: str) -> tuple[int, int]:
    """`WxH` (pixels) -> (width, height), each even and within [MIN_SIDE, MAX_SIDE].

    Raises:
        ValueError: another form, or a side out of bounds or odd."""
    m = _SIZE.match(text)
    if m is None:
        raise ValueError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, not {text!r}")
    size = int(m.group(1)), int(m.group(2))
    if not all(MIN_SIDE <= side <= MAX_SIDE and side % 2 == 0 for side in size):
        raise ValueError(
            f"{size[0]}x{size[1]}: width and height must be even and within "
            f"{MIN_SIDE}..{MAX_SIDE} pixels"
        )
    return size


class VideoRecorder:
    """Records an episode to `path` as it runs: pass `on_step` to `run_episode`, then call
    `close` (or `abort` when the episode raised). `camera`: one of CAMERAS; `size`: (width,
    height) pixels; `fps`: frames per second of simulated time; `control_dt`: the period (s)
    of the control steps `on_step` is called at. Call `select_gl` before MuJoCo is first
    imported.

    Raises (from `on_step` and `close`):
        RenderError: the GL context, the renderer or ffmpeg failed."""

    def __init__(
        self,
        path: str,
        camera: str = "tool",
        size: tuple[int, int] = DEFAULT_SIZE,
        fps: int = 25,
        control_dt: float = 0.002,
    ) -> None:
        if camera not in CAMERAS:
            raise ValueError(f"camera {camera!r}: expected one of {', '.join(CAMERAS)}")
        self.path, self.camera, self.size, self.fps = path, camera, size, fps
        self.codec = video_codec(path)
        self.frames = 0
        self._every = max(1, round(1.0 / (fps * control_dt)))
        self._follow = 1.0 - math.exp(-self._every * control_dt / TOOL_LAG_S)
        self._renderer: mujoco.Renderer | None = None
        self._view: mujoco.MjvCamera | None = None
        self._tool_site = -1
        self._writer: Generator[None, Any, None] | None = None
        self._tmp: Path | None = None  # what ffmpeg writes until `close` renames it

    def on_step(self, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        if step % self._every:
            return
        try:
            self._frame(model, data)
        except RenderError:
            raise
        except Exception as exc:  # GL and ffmpeg failures of any kind (a full disk: EPIPE)
            raise RenderError(f"{self.path}: not written: {_first_line(exc)}") from exc

    def _frame(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self._renderer is None:
            self._start(model, data)
        assert self._renderer is not None and self._view is not None
        if self.camera == "tool":
            tip = data.site_xpos[self._tool_site]
            self._view.lookat[:] += self._follow * (tip - self._view.lookat)
        self._renderer.update_scene(data, self._view)
        frame = self._renderer.render()  # a new C-contiguous (height, width, 3) uint8 array
        assert self._writer is not None
        self._writer.send(frame)
        self.frames += 1

    def _start(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        import imageio_ffmpeg
        import mujoco

        width, height = self.size
        # the offscreen framebuffer is allocated from these when the renderer is made
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        view = mujoco.MjvCamera()
        if self.camera == "tool":
            self._tool_site = model.site("tool_tip").id
            view.lookat[:] = data.site_xpos[self._tool_site]
            view.distance = TOOL_DISTANCE_M
            view.azimuth, view.elevation = TOOL_AZIMUTH_DEG, TOOL_ELEVATION_DEG
        else:
            view.lookat[:] = [0.5, 0.0, 0.3]
            view.distance, view.azimuth, view.elevation = 1.6, 135.0, -20.0
        renderer = mujoco.Renderer(model, height=height, width=width)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._renderer, self._view = renderer, view
        # ffmpeg writes a temporary file beside the video (the same suffix: it picks the
        # container by it), renamed over `path` once finished: no part of a video is left
        try:
            self._tmp = temporary_name(Path(self.path))
        except OSError as exc:
            raise RenderError(error_text(exc)) from exc
        self._writer = imageio_ffmpeg.write_frames(
            str(self._tmp),
            self.size,
            fps=self.fps,
            codec=self.codec.encoder,
            quality=None,
            macro_block_size=2,
            output_params=list(self.codec.options),
        )
        self._writer.send(None)  # starts ffmpeg

    def close(self) -> int:
        """Finishes the file; returns the number of frames written. Raises RenderError naming
        the file when ffmpeg or the rename fails (the unfinished file is removed)."""
        self._release()
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.close()  # waits for ffmpeg to finish the file
                assert self._tmp is not None
                os.replace(self._tmp, self.path)
            except Exception as exc:
                self._remove_tmp()
                raise RenderError(f"{self.path}: not written: ffmpeg: {_first_line(exc)}") from exc
            self._tmp = None
        return self.frames

    def abort(self) -> None:
        """Stops recording and removes the unfinished file (`path` is left as it was)."""
        self._release()
        if self._writer is not None:
            writer, self._writer = self._writer, None
            with contextlib.suppress(Exception):  # the file is removed either way
                writer.close()
        self._remove_tmp()

    def _remove_tmp(self) -> None:
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                self._tmp.unlink()
            self._tmp = None

    def _release(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _first_line(exc: BaseException) -> str:
    """`Type: the first line of its message` (imageio's errors append ffmpeg's whole command
    and output)."""
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
