"""Signal processing of sampled joint signals: the zero-phase Butterworth low-pass, its
noise bandwidth, the sampling rate of uniform stamps and the white noise left after
filtering (``filters``), and the same low-pass fed in blocks (``block_filter``).

May import ``io`` and ``compute``.
"""
