"""DroneShield-AI: counter-drone situational awareness.

The front door. Layers are importable as ``droneshield.core``,
``droneshield.sim``, ``droneshield.tracking``, ``droneshield.fusion``,
``droneshield.intent``, ``droneshield.swarm``.
"""
__version__ = "0.1.0"
