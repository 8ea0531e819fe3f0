from maslam.slam.errors import InputError, MaslamError


class SimError(MaslamError):
    """Raised by the simulator."""


class WorldError(SimError, InputError):
    """A world file or floor plan is missing, malformed or unusable."""
