"""One root exception; each module raises a subclass. The CLI turns any of them into a
one-line message and exit code 2 (tracebacks only with ``--debug``)."""


class CamchainError(Exception):
    """Root of every error camchain raises on purpose."""


class ConfigError(CamchainError):
    """A parameter or input file is invalid (bad value, wrong shape, unknown name)."""


class RenderError(CamchainError):
    """The simulator could not render (e.g. no EGL/OpenGL available)."""


class DetectionError(CamchainError):
    """LED detection failed on an image in a way the caller must hear about."""


class SolveError(CamchainError):
    """The factor-graph solve failed."""


class CalibrationError(CamchainError):
    """Calibration input is unusable (no board found, inconsistent image sizes...)."""


class FlexError(CamchainError):
    """Invalid input to the flex-sensor comparator."""


class TetherModelError(CamchainError):
    """Invalid input to, or divergence of, the tether dynamics model."""
