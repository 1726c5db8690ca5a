"""The studies: each builds its jobs from its arguments, runs them (runner) and writes a
results folder of JSON and PNG files."""
