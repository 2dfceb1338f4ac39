"""The model's linear structure: standard parameter names in Pinocchio's order
(``parameters``), friction models and their columns (``friction``), the observation
matrix W of paper eq. 17 and 20 (``observation``), the same regressor for many samples at
once (``batch``, compiled by ``array_program``) and the base parameters, the independent
columns of W (``base_parameters``).

May import ``io``, ``compute`` and ``signal``.
"""
