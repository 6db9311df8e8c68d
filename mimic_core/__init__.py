"""MIMIC toolkit: sidewalk-robot teleoperation logs (MCAP) read, simulated, curated and shown.

The toolkit's version is stated here and nowhere else: setuptools reads it for the package's metadata
(``[tool.setuptools.dynamic]`` in pyproject.toml) and ``mimic --version`` prints it.
"""

__version__ = "0.1.0"
