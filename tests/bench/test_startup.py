"""bench.startup runs and reports that `import dsr` leaves numba unloaded."""

from bench import startup


def test_startup_benchmark_runs_and_dsr_import_stays_numba_free(capsys):
    assert startup.main(["--runs", "1"]) == 0
    out = capsys.readouterr().out
    assert "workbench --help" in out and "import dsr" in out and "import ga" in out
    assert "numba loaded by import dsr: False" in out
