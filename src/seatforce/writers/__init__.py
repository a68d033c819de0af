"""Writing results (above the estimator): forces.csv, reports, diagnostics,
lab files and OpenSim sessions, all staged and named together
(:mod:`.atomic`)."""
