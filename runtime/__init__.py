"""The runtime: the simulated robot, scenes, the controller, skill execution and episodes.

The controller's linear algebra is on 7x7 matrices: OpenBLAS's worker threads only add
latency there (a 7x7 triangular solve took 12 ms instead of microseconds with the other core
busy), so the runtime asks for one thread unless the user chose otherwise. This must happen
before numpy is first imported to take effect.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
