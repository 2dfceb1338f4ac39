"""Identification and validation of long logs in bounded memory: the regression system
reduced to small triangular factors (``reduction``), the estimators on it
(``reduced_estimators``), the blockwise build, filter and fold of W (``stream``) and
validate's scoring of logged rows on its own states (``scoring``).

May import the layers up to ``logs``.
"""
