"""Contracts shared by every ActiveVital process: messages, codec, keys, bus, settings, service shell, recording.

Nothing here imports a service. The pure modules (``messages``, ``codec``, ``keys``, ``errors``) import
neither zenoh nor mcap; ``bus``/``service`` wrap Zenoh and ``recording`` wraps MCAP.
"""
