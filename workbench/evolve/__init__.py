"""Interactive breeding: sessions and their store, selection, lineage, the GUI, the demo."""
