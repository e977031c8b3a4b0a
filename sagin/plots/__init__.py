"""Offline figures, one style: :mod:`.render` (trajectories, links and maps of a mission) and
:mod:`.experiments` (the curves, bars and training figures of an experiment)."""
