"""The error of a training request or a stored configuration (kept apart from
:mod:`rank3dgan.trained.config`, so that :mod:`rank3dgan.trained.retired` raises it too)."""


class TrainingError(ValueError):
    """A training request that cannot run as given; the message names the fix."""
