# Study runner: study file, store, workers, verification loop, report.
