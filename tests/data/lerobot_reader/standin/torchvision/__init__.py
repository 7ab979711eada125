"""Import stand-in for torchvision in the LeRobot reader venv (no CPU torchvision wheel fits torch 2.13).

LeRobot 0.4.4 only imports torchvision on the read path of video features: it decodes with
torchcodec. Anything that would really use torchvision fails loudly here.
"""

from . import transforms  # noqa: F401


def set_video_backend(backend: str) -> None:
    raise RuntimeError("torchvision stand-in: no video reader here; LeRobot must decode with torchcodec")
