"""OpenCascade helpers shared by the STEP tests: a silent messenger and a STEP writer.

A module of its own (not `helpers.py`) so that only the tests that build STEP
files import OpenCascade.
"""

from __future__ import annotations

from pathlib import Path

from OCP.Message import Message
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer


def quiet():
    """Remove OpenCascade's message printers (its readers and writers print to stdout)."""
    messenger = Message.DefaultMessenger_s()
    for printer in list(messenger.Printers()):
        messenger.RemovePrinter(printer)


def write_step(shape, path: Path) -> Path:
    """Write ``shape`` as a STEP file at ``path`` (OpenCascade's default schema); ``path``."""
    quiet()
    writer = STEPControl_Writer()
    writer.Transfer(shape, STEPControl_AsIs)
    writer.Write(str(path))
    return path
