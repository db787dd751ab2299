"""Image making: PNG encoding, contact sheets, text and badges, image metrics (NumPy, Pillow)."""
