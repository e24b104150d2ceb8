"""The neutral core: what every layer of the stack shares and none of them owns.

The grid and its actions (``lfp_baxter.core.grid``), the data that crosses the driver interface
(``lfp_baxter.core.types``), the errors every driver raises (``lfp_baxter.core.errors``), the typed driver spec
(``lfp_baxter.core.driver_spec``), the small robot interface the learning side acts through
(``lfp_baxter.core.robot``) and atomic file writes (``lfp_baxter.core.atomic_files``). It imports numpy and the standard
library only, and nothing of ``lfp``, ``drivers``, ``calibration`` or ``robots``: each of those may
import it.
"""
