"""A payload on an identified robot: its inertia at a frame (``inertia``: the ten
parameters, the frame's transform to its joint, the payload attached to a model), the
loaded logs folded into a reduced system (``system``), its physically consistent
estimate with standard deviations and the point-mass fallback (``fit``), and the drive
gains' common scale from a payload of known mass (``gains``).

The top layer: may import every subpackage below it (``physical`` only for its stable
``log_cholesky`` maps).
"""
