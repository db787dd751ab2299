"""The workbench: wires ``ga`` and ``dsr`` together, validates against VTK, GUI and CLI."""

__version__ = "0.1.0"
__all__ = ["__version__"]
