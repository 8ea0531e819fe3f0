"""Stand-ins for the exploration loop's collaborators, for tests that drive parts of
``ExplorationRun`` without a simulator or SLAM."""


class FixedGridSlam:
    """A SLAM pipeline whose map never changes: ``grid()`` returns the grid it was given."""

    def __init__(self, grid):
        self._grid = grid

    def grid(self):
        return self._grid
