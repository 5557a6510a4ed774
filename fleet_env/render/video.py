"""Videos of episodes: MP4 (ffmpeg, via imageio-ffmpeg) or GIF (pillow), through imageio.

Two routes, both built on the envs' ``"rgb_array"`` frames:

* :func:`record_video`: any fleet env (ParallelEnv or Gymnasium view) with
  ``render_mode="rgb_array"``; frames are streamed to the file (optionally every k-th step).
* :func:`record_gym_video`: ``gymnasium.wrappers.RecordVideo`` around a registered id
  (moviepy; every step is a frame, held in memory until the episode ends).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fleet_env.recording import EpisodeRecord, record_episode
from fleet_env.validation import check_count, check_positive

VIDEO_SUFFIXES = (".mp4", ".gif")


def _video_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end in one of {VIDEO_SUFFIXES}, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


class VideoWriter:
    """Streams ``(H, W, 3)`` uint8 frames into an MP4 or GIF (chosen by the suffix).

    The video is written under a temporary name in the target folder and renamed to
    ``path`` only when it is complete, so a crash or Ctrl-C never leaves a truncated video
    under its final name. Use as a context manager: leaving the block normally finishes the
    file, an exception (``KeyboardInterrupt`` too) aborts it at once: the GIF's frames,
    which are only encoded at the end, are dropped unencoded, and the temporary is removed.
    ``frames`` counts what was appended.
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = _video_path(path)
        self.fps = check_positive("fps", fps)
        self.frames = 0
        handle, partial = tempfile.mkstemp(dir=self.path.parent, suffix=self.path.suffix,
                                           prefix=f".{self.path.stem}.partial-")
        os.close(handle)
        self._partial = Path(partial)
        self._gif_frames: list[Any] | None = None
        self._writer = None
        if self.path.suffix.lower() == ".gif":
            self._gif_frames = []      # Pillow encodes a GIF's frames together, on close
        else:
            import imageio.v2 as imageio  # lazy: only when writing video

            # macro_block_size=2: only odd frame sizes are padded (yuv420p needs even sizes).
            self._writer = imageio.get_writer(self._partial, fps=self.fps, macro_block_size=2)

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[-1] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        if self._gif_frames is not None:
            from PIL import Image  # lazy: pillow comes with imageio

            self._gif_frames.append(Image.fromarray(frame))
        else:
            self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the video and give it its final name (no file when no frame came)."""
        try:
            if self._gif_frames:
                first, *rest = self._gif_frames
                first.save(self._partial, format="GIF", save_all=True, append_images=rest,
                           duration=1000.0 / self.fps, loop=0)
            elif self._writer is not None:
                self._writer.close()
        except BaseException:
            self.abort()
            raise
        self._gif_frames, self._writer = None, None
        if self.frames:
            os.replace(self._partial, self.path)
        else:
            self._partial.unlink(missing_ok=True)

    def abort(self) -> None:
        """Stop without a video: drop the frames, stop the encoder, remove the temporary."""
        self._gif_frames = None
        writer, self._writer = self._writer, None
        try:
            if writer is not None:
                writer.close()
        finally:
            self._partial.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write frames to ``path`` (``.mp4`` or ``.gif``) at ``fps``; returns the path."""
    with VideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)
    if writer.frames == 0:
        raise ValueError("no frames to write")
    return writer.path


def record_video(env: Any, policy: Any, path: str | Path,
                 seed: int | None = None, *, fps: float | None = None, frame_every: int = 1,
                 max_steps: int | None = None, options: Mapping[str, Any] | None = None,
                 label: str = "") -> tuple[Path, EpisodeRecord]:
    """Run one episode, write every ``frame_every``-th frame to ``path`` and return the path
    and the :class:`~fleet_env.recording.EpisodeRecord` (B = 1) of the same run, so that its
    metrics and figures need no second simulation.

    ``policy`` as in :func:`~fleet_env.recording.record_episode`; ``env`` must have
    ``render_mode="rgb_array"``. ``fps`` defaults to real time,
    ``metadata["render_fps"] / frame_every``; a larger value plays the episode faster.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(f"record_video needs an env made with render_mode='rgb_array', got "
                         f"{getattr(env, 'render_mode', None)!r}")
    frame_every = check_count("frame_every", frame_every, 1)
    fps = env.metadata["render_fps"] / frame_every if fps is None else fps
    calls = [0]
    with VideoWriter(path, fps) as writer:
        def grab() -> None:
            if calls[0] % frame_every == 0:
                writer.append(env.render())
            calls[0] += 1

        record = record_episode(env, policy, seed, options=options, max_steps=max_steps,
                                label=label, on_step=grab)
    return writer.path, record


def record_gym_video(env_id: str, policy: Any, video_folder: str | Path,
                     seed: int | None = None, *, name_prefix: str = "fleet",
                     render_config: Any = None, max_steps: int | None = None,
                     **env_kwargs: Any) -> tuple[Path, EpisodeRecord]:
    """One episode of a Gymnasium id recorded by ``gymnasium.wrappers.RecordVideo`` (MP4).

    ``env_kwargs`` go to ``gym.make`` (``FleetConfig`` fields, e.g. ``max_cycles``); keep
    episodes short or frames small, RecordVideo holds every frame in memory.
    Returns the video path and the episode's record.
    """
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    folder = Path(video_folder)
    env = RecordVideo(gym.make(env_id, render_mode="rgb_array", render_config=render_config,
                               **env_kwargs),
                      str(folder), episode_trigger=lambda episode: True, name_prefix=name_prefix)
    try:
        record = record_episode(env, policy, seed, max_steps=max_steps)
    finally:
        env.close()            # also writes a recording cut short by max_steps
    return folder / f"{name_prefix}-episode-0.mp4", record
