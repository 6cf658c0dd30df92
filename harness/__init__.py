"""Co-simulation master, disturbances, references, the paper campaign and its report."""
