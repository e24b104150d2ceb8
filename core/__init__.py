"""The neutral core: what every layer of the stack shares and none of them owns.

What it holds: the grid and its actions (``grid``), the data that crosses the driver interface
(``types``), the errors every driver raises (``errors``), the typed driver spec
(``driver_spec``), the small robot interface the learning side acts through (``robot``), atomic
file writes and folder swaps (``atomic_files``), and Rerun recordings (``recording/``).

What it needs: numpy and the standard library, but for ``recording/``, which needs the
``record`` extra (rerun-sdk, pyarrow, OpenCV) and is imported only by whoever records
(tests/test_layering.py holds both). It imports nothing of ``lfp``, ``drivers``, ``calibration``
or ``robots``: each of those may import it.
"""
