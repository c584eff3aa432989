"""The package version (one place; ``hydroqft.__version__`` reads it)."""

__version__ = "0.3.0.dev0"
