"""pushbot: few-shot planar pushing of unknown objects. The application layer, composing
`hardware`, `sim_backend` and `calibration` in subpackages along the data's path: `rig` (devices
from a config), `model`, `planning`, `sessions`, `ui`, `eval` and `bench`, with `cli` (thin) and
`demo` on top; `errors` holds the application's own errors, `net` the addresses the UI and
the viewer serve on (imports `hardware` only). Each subpackage's docstring states, in a
`May import:` line, what it may import; `tests/test_layers.py` holds it to that.
"""

__version__ = "0.1.0"
