"""The package's version, as its installed distribution records it.

``pyproject.toml`` declares the version once; installing the package (a wheel, or
``pip install -e .``) writes it into the distribution's metadata, which this module reads, so
that results, run folders and ``cropnav --version`` name the version that is installed. A source
tree imported without being installed (on ``PYTHONPATH``) has no metadata: its version is
:data:`UNKNOWN`, a valid PEP 440 version that says so, rather than a number read from
``pyproject.toml``, which a wheel does not carry.

It imports nothing of the package, so that any layer can name the version without importing the
package face (:mod:`cropnav_gym`, which imports the loader and through it the layers above).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

#: The distribution's name in ``pyproject.toml``.
DISTRIBUTION = "cropnav-gym"
#: The version of a source tree that is not installed.
UNKNOWN = "0+unknown"

try:
    __version__ = version(DISTRIBUTION)
except PackageNotFoundError:
    __version__ = UNKNOWN

__all__ = ["DISTRIBUTION", "UNKNOWN", "__version__"]
