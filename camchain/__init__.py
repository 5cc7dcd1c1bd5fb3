"""camchain: localise a tethered underwater robot from a chain of camera + LED nodes.

The core (this package) never imports the simulator (`render`) or the calibration tool
(`calib`); only the CLI wires the three together.
"""

from camchain.errors import CamchainError

__version__ = "0.1.0"
__all__ = ["CamchainError", "__version__"]
