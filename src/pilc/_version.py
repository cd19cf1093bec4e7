"""The version of pilc, in one place (``pyproject.toml`` reads it; modules import it from here)."""

__version__ = "0.2.0"
