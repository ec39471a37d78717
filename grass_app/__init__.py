"""GRASS Studio desktop app (PySide6 + pyvistaqt). Talks to :mod:`core` only."""
