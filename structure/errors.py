from maslam.slam.errors import MaslamError


class StructureError(MaslamError):
    """Raised by the structured-map pipeline."""
