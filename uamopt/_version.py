"""The package version (one home; ``uamopt.__version__`` and study records read it)."""

__version__ = "0.1.0"
