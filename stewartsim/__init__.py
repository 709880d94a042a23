"""stewartsim: FMI co-simulation components for 6-DOF parallel motion platforms.

The components (C, FMI 2.0 and 3.0 co-simulation) live in components/ and are built into
fmus/ by ``stewartsim build``; this package holds the tooling around them.
"""

__version__ = "0.1.0"
