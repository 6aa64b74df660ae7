"""Worked examples of your own controller (``research/control/custom.py``): the top of the
package, so that an example may build on any controller (the registry,
``research.analysis.controllers``), a learned one included."""
