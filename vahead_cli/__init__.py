"""vahead: estimate the mass, engine power, drag and critical grade of the vehicle ahead.

Method: H. Felixson, *Vehicle Ahead Property Estimation in Heavy Duty Vehicles*,
LiTH-ISY-EX--14/4782--SE, Linköping University / Scania CV AB, 2014.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("vahead_cli")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
