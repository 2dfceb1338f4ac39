"""Joint trajectories: finite Fourier series that start and end at rest (``fourier``,
paper eq. 18), point-to-point validation motions (``point_to_point``), reading either
kind from its file (``trajectory_file``) and sampling one as the robot's controller plays
it (``sampling``).

May import the layers up to ``physical``.
"""
