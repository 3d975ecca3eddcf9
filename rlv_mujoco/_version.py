"""The package's version (pyproject.toml holds the same; tests/test_cli.py checks): a module of
its own, so that code reading it imports nothing else of the package."""

__version__ = "0.1.0"
