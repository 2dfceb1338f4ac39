"""Optimal excitation (paper section III.C-D): the problem the swarm solves (``problem``),
its criteria (``criteria``, eq. 19), the particle swarm (``pso``, eq. 1-2), the search
strategy (``search``), the Gram matrix of the base regressor (``gram``), self-collision
distances (``collision``), the optimiser (``optimiser``), the dense-grid check
(``check``) and random trajectories within the same limits (``random_trajectory``).

May import the layers up to ``trajectories``.
"""
