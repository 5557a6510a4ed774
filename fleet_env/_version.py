"""The package version, in one place (read by setuptools and by ``fleet_env.__version__``)."""

__version__ = "0.1.0"
