"""Control laws and fuzzy estimators; pure, no FMI."""
