"""Studies built from experiment runs: the paper campaign (campaign.py), batch studies on
dask (sweep.py, sweep_plot.py, the study files *.toml), the loop analysis (analysis.py),
the report (report.py, paper.py: the paper's numbers) and the benchmarks (bench.py)."""
