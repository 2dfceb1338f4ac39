"""Experiment data: the toolkit's data files (``data``), real robot logs as recorded
(``log_import``: jittery stamps, gaps, currents, windows; ``column_map``: a log's own
names and units), several segments as one system (``segments``), which signal the
velocities come from (``velocity_source``), data against the robot's limits
(``data_limits``) and simulated measurements on a true robot (``measurement``).

May import every layer below it: ``io``, ``compute``, ``signal``, ``regressor``,
``estimation``.
"""
