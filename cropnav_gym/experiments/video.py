"""Episode videos: frames from the env's ``rgb_array`` renderer, written as MP4 (H.264 through
imageio-ffmpeg's bundled ffmpeg), atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cropnav_gym.errors import require_extra
from cropnav_gym.fileio import write_atomic


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """Write (h, w, 3) uint8 frames as an MP4 at ``fps``; returns the path."""
    if not frames:
        raise ValueError("frames: need at least one frame")
    height, width = frames[0].shape[:2]
    if any(f.shape != frames[0].shape or f.dtype != np.uint8 for f in frames):
        raise ValueError("frames: every frame must be uint8 of one (h, w, 3) shape")
    require_extra("imageio_ffmpeg", "an MP4 video")
    import imageio_ffmpeg

    def write(temp_name: str) -> None:
        writer = imageio_ffmpeg.write_frames(
            temp_name,
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",  # what browsers and players expect
            macro_block_size=16,
            output_params=["-f", "mp4"],
            ffmpeg_log_level="error",
        )
        writer.send(None)
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
        writer.close()

    path = Path(path)
    write_atomic(path, write)
    return path
