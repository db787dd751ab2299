"""Headless rendering: tasks and results, the executors that map them, generation and file sheets."""
