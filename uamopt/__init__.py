"""uamopt: RIS-aided trajectory optimisation in layered Urban Air Mobility."""

from uamopt._version import __version__

__all__ = ["__version__"]
