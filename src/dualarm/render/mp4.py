"""Writing RGB frames to an H.264 MP4 (``imageio-ffmpeg``), atomically."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dualarm.errors import DualArmError, InvalidInputError, RenderError
from dualarm.io import atomic_path


def write_mp4(path: str | os.PathLike[str], frames: Iterable[NDArray[np.uint8]],
              fps: float = 30.0, quality: int = 8) -> int:
    """Write ``frames`` (``(H, W, 3)`` uint8, all the same size) to ``path`` at ``fps``.

    The file is written to a temporary name in the same folder and moved into place only
    once complete: a reader never sees a partial video, and a failure (also one raised by
    the iterator producing the frames) leaves an existing file untouched.

    Returns:
        The number of frames written.

    Raises:
        InvalidInputError: ``fps <= 0``.
        RenderError: the folder does not exist or the video cannot be written.

    """
    import imageio.v2 as imageio

    if not fps > 0:
        raise InvalidInputError(f"fps must be positive, got {fps}")
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise RenderError(f"output directory {str(directory)!r} does not exist")
    written = 0
    try:
        with atomic_path(target, suffix=".mp4") as tmp:
            writer = imageio.get_writer(str(tmp), format="FFMPEG", mode="I", fps=fps,
                                        codec="libx264", macro_block_size=16, quality=quality,
                                        pixelformat="yuv420p",
                                        output_params=["-preset", "veryfast"])
            try:
                for frame in frames:
                    writer.append_data(frame)
                    written += 1
            finally:
                writer.close()
    except DualArmError:
        raise
    except Exception as exc:
        raise RenderError(f"could not write video {str(target)!r}: {exc}") from exc
    return written


__all__ = ["write_mp4"]
