"""URDF files: reading one for loading (``reader``), checks of its content before it
becomes a model (``checks``) and writing one with identified parameters (``export``).

The top layer: it may import every other subpackage.
"""
