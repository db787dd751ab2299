"""VTK and PyVista: the bridge, VTK renderers, volume file I/O, validation, the inspector."""
