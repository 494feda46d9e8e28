"""A physics testbed for mobile-robot localization and navigation in indoor worlds.

The library does the work; the command line (``testbed.cli.main``) is a thin layer over
:func:`testbed.loop.run.run_scenario` and the world tools.
"""

__version__ = "0.1.0"
