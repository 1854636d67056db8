"""The package's version: its one source (pyproject.toml reads it; results, sweep stores and FMUs record it)."""

__version__ = "0.1.0"
