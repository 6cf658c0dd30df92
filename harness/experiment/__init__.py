"""The arm experiment on the engine: scenarios (scenario.py, scenarios/*.toml), the
master-injected disturbances and reference (disturbances.py, sources.py), one run end to
end with its metrics (runner.py), and the same closed loop without FMUs (direct.py)."""
