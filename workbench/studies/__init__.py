"""Ground truth and studies: interval arithmetic, the analytic renderer, accuracy, atlases."""
