"""The ActiveVital processes. A service imports ``activevital.common`` and never another service."""
