"""The stages' results: one frozen dataclass per stage file (``Record``), holding the numbers a
caller needs and the paths the stage wrote.

A stage builds its result, writes its file from ``result.to_json()`` and returns the result;
``<Result>.read(path)`` gives the same result back from the file (the fields the file does
not hold, such as timings, aside). The pipeline records ``result.summary()`` in
``pipeline.json``; the report reads the stage files through these types. This package imports
no stage (only ``identification.io`` and ``identification.errors``), so the report and the
command line read results without loading Pinocchio.
"""
