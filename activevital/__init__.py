"""ActiveVital: contactless vital signs from a robot-arm-mounted FMCW radar, aligned to the chest by vision."""

__version__ = "0.1.0"
