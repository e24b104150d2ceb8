"""The neutral core: what every layer of the stack shares and none of them owns.

The grid and its actions (``core.grid``), the data that crosses the driver interface
(``core.types``), the errors every driver raises (``core.errors``), the typed driver spec
(``core.driver_spec``), the small robot interface the learning side acts through
(``core.robot``) and atomic file writes (``core.atomic_files``). It imports numpy and the standard
library only, and nothing of ``lfp``, ``drivers``, ``calibration`` or ``robots``: each of those may
import it.
"""
