"""sculptcam: five-axis finishing of sculptured surfaces (A-map + S-map tool paths)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sculptcam")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+src"
