"""labkit: courseware for the rotary inverted (Furuta) pendulum lab.

The package does the numerical work the lab handout asks for; the notebooks in ``notebooks/``
compose its public functions. See README.md for how the pieces fit.
"""

from importlib.metadata import PackageNotFoundError, version

from .params import PendulumParams, example_params

try:
    __version__ = version("labkit")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+unknown"

__all__ = ["PendulumParams", "example_params", "__version__"]
